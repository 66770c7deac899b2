"""The primal-dual interior point (lmi.interior.primal_dual): its scaling and step rules against their
definitions, its optimum against closed forms, and on the co-design against the barrier
method and the independent certificate."""

import numpy as np
import pytest
from hypothesis import assume, given, settings

from lmi.ladder.codesign import codesign
from lmi.interior.codesign_barrier import BarrierError, BarrierProblem, codesign_barrier
from lmi.interior.primal_dual import nt_scaling, primal_dual_path, step_to_boundary
from ocp import PatternProblem, cycle_graph, minimal_psd_riccati
from ocp.errors import NumericalFailure
from ocp.observer import ObserverDesignError, design_observer

from .strategies import pattern_problems


def _spd(rng, n, cond=1e3):
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (Q * np.geomspace(1.0, cond, n)) @ Q.T


def test_nt_scaling_satisfies_its_definition():
    rng = np.random.default_rng(11)
    for n in (1, 3, 8):
        S, Z = _spd(rng, n), _spd(rng, n, 1e5)
        sc = nt_scaling(S, Z)
        D = sc.D
        assert np.allclose(D @ S @ D, Z, rtol=0, atol=1e-9 * np.linalg.norm(Z, 2))
        lam = np.diag(sc.lam)
        assert np.allclose(sc.R.T @ S @ sc.R, lam, atol=1e-9 * sc.lam.max())
        assert np.allclose(sc.R_inv @ Z @ sc.R_inv.T, lam, atol=1e-9 * sc.lam.max())


def test_step_to_boundary_is_where_the_smallest_eigenvalue_vanishes():
    rng = np.random.default_rng(12)
    S = _spd(rng, 6)
    dS = rng.normal(size=(6, 6))
    dS = dS + dS.T
    a = step_to_boundary(S, dS)
    assert np.isfinite(a)
    assert np.linalg.eigvalsh(S + 0.999 * a * dS)[0] > 0
    assert np.linalg.eigvalsh(S + 1.001 * a * dS)[0] < 0
    assert step_to_boundary(S, np.eye(6)) == np.inf


class _LargestEigenvalue:
    """minimise t subject to t I - A > 0 and t - b > 0: the optimum is max(lambda_max(A), b)."""

    nv = 1

    def __init__(self, A, b):
        self.A, self.b, self.n = A, b, A.shape[0]

    def slacks(self, x):
        return [x * np.eye(self.n) - self.A, np.array([[x - self.b]])]

    def slack_map(self, d):
        return [d * np.eye(self.n), np.array([[d]])]

    def adjoint(self, Xs):
        return np.array([np.trace(Xs[0]) + Xs[1][0, 0]])

    def hessian(self, Ds):
        return np.array([[np.sum(Ds[0] * Ds[0]) + Ds[1][0, 0] ** 2]])

    def direction(self, dx):
        return float(dx[0])

    def moved(self, x, d, step):
        return x + step * d

    def objective(self, x):
        return x


@pytest.mark.parametrize("b_offset", [-1.0, 1.0])
def test_primal_dual_finds_the_largest_eigenvalue(b_offset):
    rng = np.random.default_rng(13)
    A = rng.normal(size=(7, 7))
    A = A + A.T
    lmax = np.linalg.eigvalsh(A)[-1]
    pb = _LargestEigenvalue(A, lmax + b_offset)
    x0 = lmax + 5.0
    # a strictly feasible dual: tr(Z_0) + z_1 = 1
    Zs = [np.eye(7) * 0.5 / 7, np.array([[0.5]])]
    x, Zs, status, info = primal_dual_path(pb, x0, Zs, tol=1e-10)
    assert status == "converged", info
    assert x == pytest.approx(max(lmax, lmax + b_offset), rel=1e-9)
    assert info["gap_bound"] <= 1e-10 * abs(x) + 1e-300
    assert info["newton_steps"] <= 30


@pytest.fixture(scope="module")
def per_leader_case():
    # 6-cycle, a = 2, four leaders: W(0) is not Hurwitz, so the optimum chi is positive
    pr = PatternProblem(cycle_graph(6), np.array([1, 1, -1, -1, -1, 1.0]), [0, 1, 2, 3], 2.0)
    return pr, design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)


def test_dual_start_is_strictly_feasible(per_leader_case):
    pr, d = per_leader_case
    for per, y in ((True, False), (False, True)):
        bp = BarrierProblem(pr, d, per, y, 1e-7)
        x = bp.feasible_start()
        bp.tau = bp.tau_z = 1e4 * float(np.trace(x[1][0]))
        Zs = bp.dual_start(x)
        r = -bp.adjoint(Zs)
        r[0] += 1.0
        assert np.linalg.norm(r) <= 1e-9 * max(np.abs(bp.adjoint([np.abs(Z) for Z in Zs])).max(), 1)
        assert all(np.linalg.eigvalsh(Z)[0] > 0 for Z in Zs)


def test_primal_dual_agrees_with_the_barrier_method_per_leader(per_leader_case):
    # two interior-point methods on one SDP: each chi is a strictly feasible point, each
    # within its gap of the optimum
    pr, d = per_leader_case
    chi_pd, _, st_pd, info_pd = codesign_barrier(pr, d, True, method="primal_dual")
    chi_b, _, st_b, _ = codesign_barrier(pr, d, True, method="barrier")
    assert st_pd == "converged" and st_b == "converged"
    assert chi_b > 1.0
    assert abs(chi_pd - chi_b) <= 1e-5 * chi_b
    assert info_pd["newton_steps"] < 60
    r = codesign(pr, d, per_leader=True)
    assert r.certified and r.solver == "primal_dual", r.reason


@settings(max_examples=12, deadline=None, derandomize=True)
@given(pattern_problems(min_n=3, max_n=6))
def test_primal_dual_and_barrier_agree_on_random_graphs(pr):
    """On random connected graphs the two interior points reach the same per-leader optimum
    (each chi is a strictly feasible point), and auto's is certified."""
    assume(pr.m >= 2 and pr.m * pr.N <= 60)
    try:
        d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    except (ValueError, ObserverDesignError, NumericalFailure):   # no observer for this graph
        assume(False)
    try:
        chi_pd, _, st_pd, _ = codesign_barrier(pr, d, True, method="primal_dual")
    except BarrierError:   # no strictly feasible start (the paper's T), for either method
        assume(False)
    chi_b, _, st_b, _ = codesign_barrier(pr, d, True, method="barrier")
    # both stop at a gap relative to max(chi, 1e-6 chi_start): chi ~ 0 is decided absolutely
    scale = BarrierProblem(pr, d, True, False, 1e-7).feasible_start()[0]
    if st_pd == "converged" and st_b == "converged":
        # the primal-dual chi is within its gap (1e-6) of the optimum, so at most that above
        # the barrier's feasible chi; the barrier's gap bound nu / t assumes an exactly centred
        # point, and its chi can lie further above (the agreement asked of it is looser)
        assert chi_pd <= chi_b * (1 + 2e-6) + 1e-6 * scale
        assert chi_b <= chi_pd * (1 + 1e-4) + 1e-6 * scale
    r = codesign(pr, d, per_leader=True)
    assert r.certified, r.reason


def test_auto_keeps_the_primal_dual_point_when_the_barrier_after_it_is_worse(monkeypatch):
    """The barrier runs after a primal-dual method that did not converge; its point is
    returned only when it is certified and lower (stand-in results, the rule alone)."""
    import lmi.ladder.codesign as cd
    from lmi.rung import RungResult, RungStatus

    def fake(chis):
        def run(problem, design, per_leader, use_y, budget, method):
            chi, certified = chis[method]
            return RungResult("codesign_per_leader", chi, chi, certified, 1.0, f"{method} ran",
                              solver=method, T_list=[],
                              status=(RungStatus.STALLED if method == "primal_dual"
                                      else RungStatus.OPTIMUM))
        return run

    for chis, winner in ((({"primal_dual": (10.0, True), "barrier": (12.0, True)}), "primal_dual"),
                         (({"primal_dual": (10.0, True), "barrier": (9.0, True)}), "barrier"),
                         (({"primal_dual": (10.0, True), "barrier": (9.0, False)}), "primal_dual"),
                         (({"primal_dual": (10.0, False), "barrier": (12.0, True)}), "barrier")):
        monkeypatch.setattr(cd, "_codesign_by_interior_point", fake(chis))
        r = cd._codesign(None, None, True, "auto", False, None)
        assert r.solver == winner and r.seconds == 2.0
        other = "barrier" if winner == "primal_dual" else "primal-dual"
        assert f"the {other} method" in r.reason
