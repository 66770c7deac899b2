"""The co-design's dual bound (lmi.proofs.dual_bound): below a second solver's optimum of the
same SDP, below every feasible point (weak duality on random graphs), and never proven for
a point outside the dual cone."""

import numpy as np
import pytest
from hypothesis import assume, given, settings, strategies as st

from lmi.interior.codesign_barrier import BarrierError, codesign_barrier
from lmi.ladder.codesign import optimum_by_gap
from lmi.proofs.dual_bound import OPTIMUM_GAP, BoundStatus, DualBound, codesign_dual_bound
from lmi.rung import RungResult, RungStatus
from ocp import PatternProblem, cycle_graph, minimal_psd_riccati
from ocp.errors import NumericalFailure
from ocp.observer import ObserverDesignError, design_observer, error_matrix

from .strategies import pattern_problems


@pytest.fixture(scope="module")
def case():
    # 6-cycle, a = 2, four leaders: W(0) is not Hurwitz, so the optimum chi is positive
    pr = PatternProblem(cycle_graph(6), np.array([1, 1, -1, -1, -1, 1.0]), [0, 1, 2, 3], 2.0)
    return pr, design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)


def _clarabel_optimum(pr, d, per_leader, tau):
    """The trace-bounded co-design's optimum by Clarabel: the same SDP, a second solver."""
    import cvxpy as cp
    N, m = pr.N, pr.m
    W0 = error_matrix(pr, d, 0.0)
    s = float(np.linalg.norm(W0, 2))
    Ts = ([cp.Variable((N, N), symmetric=True) for _ in range(m)] if per_leader
          else [cp.Variable((N, N), symmetric=True)] * m)
    chi = cp.Variable()
    Tbar = cp.bmat([[Ts[j] if j == k else np.zeros((N, N)) for k in range(m)]
                    for j in range(m)])
    TW = Tbar @ (W0 / s)
    M = TW + TW.T - (2 / s) * chi * np.kron(d.L1, np.eye(N))
    cons = [(M + M.T) / 2 << 0]
    for T in (Ts if per_leader else Ts[:1]):
        cons += [T >> np.eye(N), cp.trace(T) <= tau]
    cp.Problem(cp.Minimize(chi), cons).solve(solver="CLARABEL")
    return float(chi.value)


@pytest.mark.parametrize("per_leader", [True, False])
def test_the_bound_lies_just_below_the_optimum(case, per_leader):
    """Every dual iterate's proven bound lies below the primal point (feasible: checked here
    from its T_j), the best within the optimum's gap rule of it, and Clarabel's optimum of
    the same SDP (a second solver) lies between them to its own accuracy."""
    pr, d = case
    N, m = pr.N, pr.m
    chi, T_list, status, info = codesign_barrier(pr, d, per_leader, consensus_term=False)
    assert status == "converged"
    Tb = np.zeros((m * N, m * N))
    for j, T in enumerate(T_list):
        Tb[j * N:(j + 1) * N, j * N:(j + 1) * N] = T
    W0 = error_matrix(pr, d, 0.0)
    M = Tb @ W0 + W0.T @ Tb - 2 * chi * np.kron(d.L1, np.eye(N))
    assert np.linalg.eigvalsh((M + M.T) / 2)[-1] < 0
    assert min(np.linalg.eigvalsh(T)[0] for T in T_list) >= 1 - 1e-9
    assert max(np.trace(T) for T in T_list) <= info["trace_bound"]
    bounds = []
    for Z in info["Z"]:
        b = codesign_dual_bound(pr, d, Z, per_leader, trace_bound=info["trace_bound"])
        assert b.status is not BoundStatus.NOT_DUAL_FEASIBLE, b.detail
        if b.status is BoundStatus.PROVEN:
            bounds.append(b.value)
    assert max(bounds) <= chi
    assert max(bounds) >= chi * (1 - OPTIMUM_GAP)
    opt = _clarabel_optimum(pr, d, per_leader, info["trace_bound"])
    assert max(bounds) * (1 - 1e-4) <= opt <= chi * (1 + 1e-4)


def _seeded_spd(seed, n):
    rng = np.random.default_rng(seed)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    return (Q * np.geomspace(1.0, 1e3, n)) @ Q.T


@settings(max_examples=15, deadline=None, derandomize=True)
@given(pattern_problems(min_n=3, max_n=6), st.integers(0, 2 ** 31 - 1))
def test_weak_duality_on_random_graphs(pr, seed):
    """Every proven bound, from the solver's dual point or a random one, lies below the chi of
    a feasible point constructed apart from the solver: the paper's T scaled to T >= I, at a
    power of two chi for which its LMI holds."""
    assume(pr.m >= 2 and pr.m * pr.N <= 60)
    try:
        d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    except (ValueError, ObserverDesignError, NumericalFailure):
        assume(False)
    N, m = pr.N, pr.m
    T = (d.T + d.T.T) / 2
    T = T / np.linalg.eigvalsh(T)[0]
    W0 = error_matrix(pr, d, 0.0)
    Tb = np.kron(np.eye(m), T)
    A = Tb @ W0 + W0.T @ Tb
    Lt = 2 * np.kron(d.L1, np.eye(N))
    # a feasible chi by doubling (the LMI holds for all chi above its least one)
    chi_feasible = next((2.0 ** k for k in range(-20, 60)
                         if np.linalg.eigvalsh(A - 2.0 ** k * Lt)[-1]
                         < -1e-9 * np.linalg.norm(A, 2)), None)
    assume(chi_feasible is not None)
    tau = 2.0 * float(np.trace(T))
    points = [_seeded_spd(seed, m * N)]
    try:
        _, _, _, info = codesign_barrier(pr, d, True, consensus_term=False)
        points += info["Z"][-2:]
    except BarrierError:
        pass
    for Z in points:
        for per_leader in (True, False):
            b = codesign_dual_bound(pr, d, Z, per_leader, trace_bound=tau)
            if b.status is BoundStatus.PROVEN:
                assert b.value <= chi_feasible * (1 + 1e-12)


def test_a_point_outside_the_dual_cone_is_never_proven(case):
    pr, d = case
    n = pr.m * pr.N
    b = codesign_dual_bound(pr, d, -np.eye(n), True, trace_bound=1e3)
    assert b.status is BoundStatus.NOT_DUAL_FEASIBLE and b.value is None
    # without a trace bound no shift is allowed: Z = I leaves a D_j with a negative direction
    W0 = error_matrix(pr, d, 0.0)
    D = (W0 + W0.T)[:pr.N, :pr.N]
    assert np.linalg.eigvalsh(D)[0] < 0
    b = codesign_dual_bound(pr, d, np.eye(n), True)
    assert b.status is BoundStatus.NOT_DUAL_FEASIBLE, b.detail


def test_an_optimum_needs_a_proven_bound_within_the_gap():
    """The rule alone, on stand-in results: OPTIMUM survives only a proven gap <= 1e-3."""
    def rung(value):
        bound = None if value is None else DualBound(BoundStatus.PROVEN, value)
        return RungResult("codesign_per_leader", 100.0, 100.0, True, 1.0, "converged",
                          status=RungStatus.OPTIMUM, dual_bound=bound)
    assert optimum_by_gap(rung(99.95)).status is RungStatus.OPTIMUM
    r = optimum_by_gap(rung(99.0))
    assert r.status is RungStatus.FEASIBLE and "1.0e-02" in r.limit
    assert r.point == "feasible: " + r.limit
    r = optimum_by_gap(rung(None))
    assert r.status is RungStatus.FEASIBLE and "no dual point" in r.limit
