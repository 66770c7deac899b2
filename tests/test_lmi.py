import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lmi.proofs.certificate import certify
from lmi.ladder.chi import lmi_fixed_T, lmi_schur
from lmi.closed_form import closed_form_fixed_T, closed_form_schur
from lmi.ladder.codesign import codesign
from lmi.rung import RungStatus
from lmi.interior.scalar_barrier import scalar_lmi_barrier
from ocp import minimal_psd_riccati
from ocp.observer import design_observer, error_matrix, paper_chi_bound, stability_threshold

from .problems import path_design


@pytest.fixture(scope="module")
def small():
    from scenarios import load_scenario
    sc = load_scenario("path_5")
    pr = sc.problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    return pr, design_observer(pr, ric.P)


def test_schur_closed_form_is_paper_bound(small):
    pr, d = small
    assert closed_form_schur(d) == pytest.approx(paper_chi_bound(d), rel=1e-14)


@pytest.mark.parametrize("fn", [lmi_schur, lmi_fixed_T], ids=["schur", "fixed_T"])
def test_three_solvers_certify_the_same_scalar_lmi(small, fn):
    """Three interior points on the same one-variable LMI: all certified, the same chi."""
    pr, d = small
    a, b, c = fn(pr, d, "cvxopt"), fn(pr, d, "clarabel"), fn(pr, d, "auto")
    assert a.certified and b.certified and c.certified, (a.reason, b.reason, c.reason)
    assert (a.solver, b.solver, c.solver) == ("cvxopt", "clarabel", "barrier")
    assert a.chi == pytest.approx(b.chi, rel=1e-5)
    assert c.chi == pytest.approx(a.chi, rel=1e-5)
    assert c.checks["barrier_bracket_relative"] <= 1e-9


@settings(max_examples=40, deadline=None)
@given(st.integers(0, 2 ** 32 - 1), st.integers(0, 6), st.integers(1, 30),
       st.integers(1, 4))
def test_scalar_barrier_brackets_a_constructed_optimum(seed, n1, k, top):
    """c* = lambda_max of a Schur complement built from a chosen spectrum (with a ``top``-fold
    top eigenvalue): the returned c is strictly feasible and the bracket holds c*."""
    rng = np.random.default_rng(seed)
    lam = np.sort(rng.uniform(-3.0, 3.0, k))
    lam[-min(top, k):] = lam[-1]
    Q = np.linalg.qr(rng.standard_normal((k, k)))[0]
    S0 = (Q * lam) @ Q.T
    F11 = -np.eye(n1) - np.diag(rng.uniform(0, 2, n1))      # -F0_11 > 0
    X = rng.standard_normal((n1, k))
    # F0_22 chosen so that F0_22 + X^T (-F0_11)^{-1} X = S0
    F22 = S0 - X.T @ np.linalg.solve(-F11, X)
    F0 = np.block([[F11, X], [X.T, F22]])
    r = scalar_lmi_barrier(F0, k)
    assert r.status == "converged", r
    cstar = lam[-1]
    scale = max(abs(cstar), 1.0) * np.linalg.cond(np.block([[-F11, X], [X.T, np.eye(k)]]))
    assert r.lower_bound <= cstar + 1e-12 * scale
    assert r.c >= cstar - 1e-12 * scale
    assert r.gap <= 1e-9 * max(abs(r.c), 1.0)
    F = -F0.copy()
    F[n1:, n1:] += r.c * np.eye(k)
    np.linalg.cholesky(F)                                     # strictly feasible


def test_scalar_barrier_reports_infeasibility():
    F0 = np.diag([1.0, 0.0])      # -F0_11 = -1: F(c) is never positive definite
    r = scalar_lmi_barrier(F0, 1)
    assert r.status == "infeasible" and r.c is None and "for any c" in r.reason


def test_schur_lmi_reproduces_bound_16(small):
    pr, d = small
    r = lmi_schur(pr, d)
    assert r.certified, r.reason
    assert r.chi == pytest.approx(paper_chi_bound(d), rel=1e-3)   # inflated by the ladder
    assert r.chi >= paper_chi_bound(d) * (1 - 1e-9)


def test_fixed_T_lmi_matches_generalised_eigenvalue(small):
    pr, d = small
    r = lmi_fixed_T(pr, d)
    cf, top = closed_form_fixed_T(d, pr.N)
    assert top < 0   # Phi_cc = -I/m < 0 (sum Lambda_j = -I, K annihilates consensus)
    assert r.certified, r.reason
    assert r.chi == pytest.approx(cf, rel=2e-3)
    # at the closed form the condition is on the boundary: just below it is indefinite
    M = d.Phi - 2 * cf * (1 - 1e-6) * np.kron(d.L1, np.eye(pr.N))
    assert np.linalg.eigvalsh(M).max() > 0


def test_ladder_is_monotone_and_above_threshold(small):
    pr, d = small
    thr = stability_threshold(pr, d).threshold
    cf, _ = closed_form_fixed_T(d, pr.N)
    assert thr <= cf * (1 + 1e-9) <= paper_chi_bound(d) * (1 + 1e-9)


def test_perturbed_certificate_is_rejected(small):
    pr, d = small
    cf, _ = closed_form_fixed_T(d, pr.N)
    bad = 0.9 * cf   # a claimed chi below the exact minimum of the LMI
    M = d.Phi - 2 * bad * np.kron(d.L1, np.eye(pr.N))
    ok, why, _ = certify(pr, d, "perturbed", bad, None, M, -1)
    assert not ok and "not negative definite" in why


def test_certifier_rejects_non_hurwitz(paper):
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    thr = stability_threshold(pr, d).threshold
    chi = 0.5 * thr
    assert np.linalg.eigvals(error_matrix(pr, d, chi)).real.max() > 0
    # give the certifier a matrix that is (falsely) definite: the Hurwitz check must catch it
    ok, why, _ = certify(pr, d, "forged", chi, None, -np.eye(4), -1)
    assert not ok and "Hurwitz" in why


def test_codesign_barrier_agrees_with_clarabel_common_T():
    # two independent interior-point methods on the same SDP (Clarabel through cvxpy, and the
    # structure-exploiting barrier); both points are certified, so both chi are feasible
    pr, d = path_design(6, 4)
    rb = codesign(pr, d, per_leader=False, solver="barrier")
    rc = codesign(pr, d, per_leader=False, solver="clarabel")
    assert rb.certified and rc.certified, (rb.reason, rc.reason)
    # both are inflated by >= 1e-6 before certification, and Clarabel's gap tolerance (1e-7)
    # is absolute in the scaled problem, ~1e-5 of chi ~ 0.027 here
    assert abs(rb.chi - rc.chi) <= 5e-5 * rc.chi
    # a certified Lyapunov chi can never be below the same design's true threshold
    # the ceiling far above the certified chi, so that the scan decides independently
    thr = stability_threshold(pr, d, rb.T_list, ceiling=1e3 * rb.chi).threshold
    assert thr <= rb.chi


def test_consensus_term_tightens_common_T_and_is_certified():
    # P = I (x) T + 1 1^T (x) Y contains the block-diagonal V (Y = 0), so the optimum can only
    # drop; the certified chi stays above the design's own threshold (bisection on W)
    from ocp import PatternProblem, cycle_graph
    from lmi.interior.codesign_barrier import codesign_barrier
    # 6-cycle, a = 2, four leaders: the common-T design's threshold is positive (measured 103)
    pr = PatternProblem(cycle_graph(6), np.array([1, 1, -1, -1, -1, 1.0]), [0, 1, 2, 3], 2.0)
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    chi0 = codesign_barrier(pr, d, per_leader=False, consensus_term=False)[0]
    r = codesign(pr, d, per_leader=False, solver="barrier")
    assert r.certified, r.reason
    assert r.chi < chi0
    thr = stability_threshold(pr, d, r.T_list, ceiling=1e3 * r.chi).threshold
    assert thr <= r.chi <= 2 * thr


def test_certifier_rejects_an_indefinite_consensus_term():
    # a forged Y with T + m Y indefinite makes P indefinite: the certificate must fail
    from lmi.proofs.certificate import certify_codesign
    pr, d = path_design(6, 4)
    r = codesign(pr, d, per_leader=False, solver="barrier")
    T = r.T_list[0]
    bad = certify_codesign(pr, d, "forged", r.chi, r.T_list, "forged", 0.0, Y=-2 * T / pr.m)
    assert not bad.certified and "definite" in bad.reason


def test_codesign_per_leader_zero_threshold(small):
    # path_5: W(0) is already Hurwitz, so the optimum is chi = 0 (approached, never reached)
    pr, d = small
    r = codesign(pr, d, per_leader=True, solver="barrier")
    assert r.certified, r.reason
    assert 0 < r.chi < 1e-9 * closed_form_fixed_T(d, pr.N)[0]
    assert min(np.linalg.eigvalsh(T).min() for T in r.T_list) >= 1 - 1e-9


def test_too_large_per_leader_codesign_falls_back_to_per_leader_scalings(paper, monkeypatch):
    """Where the full Newton system does not fit, T_j = s_j T: a certified feasible point of
    the per-leader co-design, so its effective gain lies between the full co-design's
    optimum and the fixed-T LMI's (uniform s_j is in the restricted family)."""
    import lmi.interior.codesign_barrier
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    full = codesign(pr, d, per_leader=True, solver="barrier")
    fixed = lmi_fixed_T(pr, d)
    monkeypatch.setattr(lmi.interior.codesign_barrier, "MAX_HESSIAN_BYTES", 1.0)
    r = codesign(pr, d, per_leader=True, solver="barrier")
    assert r.certified, r.reason
    assert "does not fit" in r.reason and "s_j T" in r.reason
    Tm = np.linalg.eigvalsh(d.T).min()
    for Tj, s in zip(r.T_list, r.checks["scalings"]):
        assert np.allclose(Tj, s * d.T, rtol=1e-14, atol=0) and s * Tm >= 1 - 1e-12
    assert full.effective_gain * (1 - 1e-6) <= r.effective_gain <= fixed.effective_gain * (1 + 1e-5)


def test_restricted_codesign_keeps_its_start_when_the_budget_cannot_afford_the_path(
        paper, monkeypatch):
    """Measured on its first Newton system, a budget for fewer than MIN_AFFORDABLE_STEPS
    steps is not spent: the start (uniform s_j, the paper's T up to scale) is returned at
    once, certified, and its effective gain is the fixed-T LMI's (the same LMI up to scale)."""
    import lmi.interior.codesign_barrier
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    fixed = lmi_fixed_T(pr, d)
    monkeypatch.setattr(lmi.interior.codesign_barrier, "MAX_HESSIAN_BYTES", 1.0)
    monkeypatch.setattr(lmi.interior.codesign_barrier, "MIN_AFFORDABLE_STEPS", 10 ** 9)
    r = codesign(pr, d, per_leader=True, solver="barrier", gflop=300.0)
    assert r.certified, r.reason
    assert "the barrier was not begun" in r.reason and r.checks["newton_steps"] == 0
    s = r.checks["scalings"]
    assert s == r.checks["start_scalings"] and len(set(s)) == 1
    assert r.effective_gain == pytest.approx(fixed.effective_gain, rel=1e-5)


def test_scaled_barrier_chi_derivatives_match_finite_differences_on_a_7x7_grid():
    """At the restricted co-design's start on stripes_7x7 (chi ~ 1e16, F's consensus block
    O(1)), the barrier's chi gradient, chi curvature and mixed terms against central
    differences of its own barrier value and gradient (formed in the original basis, the
    chi gradient's O(1/chi) terms were lost under the rounding of the O(1) block: half
    its value)."""
    from lmi.interior.codesign_barrier import ScaledBarrierProblem
    from scenarios import load_scenario
    pr = load_scenario("stripes_7x7").problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    sp = ScaledBarrierProblem(pr, d, 1e-7)
    chi, sv = sp.feasible_start()
    t = sp.nu / chi
    g, H = sp.newton_system((chi, sv), t)
    h = 1e-4 * chi
    fd = (sp.phi((chi + h, sv), t) - sp.phi((chi - h, sv), t)) / (2 * h)
    gp, _ = sp.newton_system((chi + h, sv), t)
    gm, _ = sp.newton_system((chi - h, sv), t)
    dg = (gp - gm) / (2 * h)
    # central differences: O(h^2) relative truncation, 1e-8 here
    assert g[0] == pytest.approx(fd, rel=1e-6)
    assert H[0, 0] == pytest.approx(dg[0], rel=1e-6)
    assert np.allclose(H[1:, 0], dg[1:], rtol=1e-5, atol=1e-6 * np.abs(dg[1:]).max())


def test_scaled_codesign_lmi_is_the_same_matrix_in_the_leader_eigenbasis(paper):
    """F of the restricted co-design in the basis V (x) I of L_1's eigenvectors is the LMI of
    its docstring, -sum_j s_j (C_j + C_j^T) + chi Lt - margin I, under that orthogonal
    congruence; and there it stays positive definite however large chi grows past its
    feasible start (chi Lt is zero on the consensus block in that basis), as it does in
    exact arithmetic."""
    from lmi.interior.codesign_barrier import ScaledBarrierProblem, codesign_data
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    sp = ScaledBarrierProblem(pr, d, 1e-7)
    chi, sv = sp.feasible_start()
    S = np.kron(sp.V, np.eye(sp.N))
    assert np.allclose(S.T @ S, np.eye(sp.n), atol=1e-14)
    SC = np.repeat(sv, sp.N)[:, None] * sp.C
    _, Lt, _ = codesign_data(pr, d)
    original = -(SC + SC.T) + chi * Lt - sp.margin * np.eye(sp.n)
    F = sp.F(chi, sv)
    assert np.linalg.norm(F - S.T @ original @ S, 2) <= 1e-12 * np.linalg.norm(original, 2)
    assert all(np.isfinite(sp.phi((chi * 2.0 ** k, sv), 0.0)) for k in range(0, 160, 8))


@pytest.mark.slow
def test_per_leader_codesign_on_paper_beats_paper_T(paper):
    # the certified effective gain is far below the paper T's at its own threshold
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    r = codesign(pr, d, per_leader=True, solver="barrier")
    assert r.certified, r.reason
    thr_paper = stability_threshold(pr, d).threshold
    eff_paper = thr_paper / np.linalg.eigvalsh(d.T).min()
    assert r.effective_gain <= eff_paper / 20
    assert stability_threshold(pr, d, r.T_list, ceiling=1e3 * r.chi).threshold <= r.chi


def test_lyapunov_certificate_agrees_with_the_spectrum(paper):
    # Lyapunov's theorem against eigenvalues: just above the threshold W is Hurwitz and a
    # positive definite P exists; below it (W has a right half-plane eigenvalue) it cannot
    from lmi.proofs.certificate import lyapunov_certificate
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    thr = stability_threshold(pr, d).threshold
    ok, checks = lyapunov_certificate(pr, d, 1.01 * thr)
    assert ok, checks
    ok, _ = lyapunov_certificate(pr, d, 0.5 * thr)
    assert not ok


def test_random_graphs_common_T_certificate_is_never_below_the_threshold():
    """On 12 seeded random graphs, a certified co-design chi (consensus term included) makes
    W(chi) Hurwitz (numpy) and never lies below the design's own threshold found by
    bisection; at least 9 of the 12 are certified, and each of the others says why."""
    from .strategies import observer_cases
    certified = 0
    for pr, des in observer_cases(12, seed=7):
        r = codesign(pr, des, per_leader=False, solver="barrier")
        if not r.certified:
            assert r.reason
            continue
        certified += 1
        W = error_matrix(pr, des, r.chi, r.T_list)
        assert np.linalg.eigvals(W).real.max() < 0
        thr = stability_threshold(pr, des, r.T_list, ceiling=1e3 * r.chi).threshold
        assert thr is not None and thr <= r.chi * (1 + 1e-6)
    assert certified >= 9


def test_barrier_work_budget_returns_a_feasible_point_and_says_so():
    """Stopped by its work budget (a count of Newton systems at their estimated flops), the
    barrier's iterate is strictly feasible: when certified, its chi can only lie above the
    converged co-design's, and the steps taken are those the budget affords."""
    from lmi.interior.codesign_barrier import newton_flops
    pr, d = path_design(6, 4)
    full = codesign(pr, d, per_leader=True, solver="barrier")
    steps = 15
    early = codesign(pr, d, per_leader=True, solver="barrier",
                     gflop=steps * newton_flops(pr.m, pr.N, True) / 1e9)
    assert early.status is RungStatus.BUDGET and early.limit == "work budget"
    assert "work budget" in early.reason and early.point == "feasible: work budget"
    assert full.checks["newton_steps"] > steps >= early.checks["newton_steps"] > 0
    if early.certified:
        assert early.chi >= full.chi * (1 - 1e-9)


def test_barrier_work_budget_is_the_same_under_any_clock():
    """The work budget reads no clock: a clock that runs a thousand times fast gives the same
    point, bit for bit."""
    from lmi.interior.codesign_barrier import newton_flops
    from ocp.clock import use_clock
    pr, d = path_design(6, 4)
    g = 15 * newton_flops(pr.m, pr.N, True) / 1e9
    real = codesign(pr, d, per_leader=True, solver="barrier", gflop=g)
    ticks = iter(range(10 ** 9))
    with use_clock(lambda: 1000.0 * next(ticks)):
        fast = codesign(pr, d, per_leader=True, solver="barrier", gflop=g)
    assert fast.chi == real.chi and fast.checks["newton_steps"] == real.checks["newton_steps"]
    assert all(np.array_equal(a, b) for a, b in zip(fast.T_list, real.T_list))


def test_barrier_budget_spent_before_the_first_centring():
    """A work budget below the fewest affordable Newton systems returns the start at once;
    so does the user's time limit, under a clock that runs fast."""
    from ocp.clock import use_clock
    pr, d = path_design(6, 4)
    r = codesign(pr, d, per_leader=False, solver="barrier", gflop=1e-9)
    assert "work budget" in r.reason and "not begun" in r.reason
    assert r.checks["newton_steps"] == 0
    ticks = iter(range(10 ** 9))
    with use_clock(lambda: 1.0 * next(ticks)):     # one second per reading
        t = codesign(pr, d, per_leader=False, solver="barrier", max_seconds=5.0)
    assert "time limit" in t.reason and t.wall_clock


def test_threshold_of_a_multiple_of_the_paper_T_is_that_multiple(paper):
    """W(chi) for T_j = alpha T is the paper's W(chi / alpha): the bisected threshold of the
    scaled design is alpha times the paper's, which the ladder uses for such co-designs."""
    from lmi.ladder import paper_T_multiple
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    alpha = 3.7
    T_list = [alpha * d.T] * pr.m
    assert paper_T_multiple(d, T_list) == pytest.approx(alpha, rel=1e-15)
    base = stability_threshold(pr, d).threshold
    # W with alpha T at chi is the paper's W at chi / alpha: alpha x (16) proves it
    scaled = stability_threshold(pr, d, T_list, ceiling=alpha * paper_chi_bound(d)).threshold
    assert base > 1 and scaled == pytest.approx(alpha * base, rel=3e-6)
    other = [alpha * d.T] * (pr.m - 1) + [alpha * d.T + 1e-6 * np.eye(pr.N)]
    assert paper_T_multiple(d, other) is None


def test_first_feasible_doubling_is_the_linear_scan_in_fewer_tests():
    """The first k of start 2^k, k = 0, 1, ..., where a test passes on a window of k (a
    definiteness test in floating point fails again where the coupling buries the rest),
    as the linear scan finds it, in about k / 4 + 3 tests."""
    from lmi.interior.newton import first_feasible_doubling
    for start in (1.0, 3.7):
        for k_star, width in [*((k, 1000) for k in range(12)), (83, 12), (83, 1), (97, 2),
                              (99, 5), (100, 5)]:
            calls = []

            def test(x):
                calls.append(x)
                k = round(np.log2(x / start))
                return ("at", x) if k_star <= k < k_star + width else None
            x, out = first_feasible_doubling(test, start, 99)
            if k_star > 99:
                assert (x, out) == (None, None)
            else:
                assert x == start * 2.0 ** k_star and out == ("at", x)
            if width >= 4 and k_star <= 99:
                assert len(calls) <= k_star / 4 + 5


def test_first_feasible_doubling_tries_only_the_exponents_near_gives_where_strides_miss():
    """A window of width 1 between the strides: without ``near`` every k is tried in order;
    with it only the exponents it returns, so a window it names is found and one it does
    not name is not."""
    from lmi.interior.newton import first_feasible_doubling
    for k_star, near, found in [(45, [45, 46], True), (45, [60, 61], False), (45, [], False)]:
        calls = []

        def test(x):
            calls.append(round(np.log2(x)))
            return True if calls[-1] == k_star else None
        x, _ = first_feasible_doubling(test, 1.0, 99, near=lambda: near)
        assert (x == 2.0 ** k_star) if found else x is None
        strides = set(range(0, 100, 4)) | {99}
        assert set(calls) <= strides | set(near)


def test_a_failed_consensus_block_is_not_inflated_again(small, monkeypatch):
    """The consensus block U_c^T base U_c does not depend on chi: once it fails, a larger chi
    cannot pass, so the inflations stop; a failure elsewhere tries every inflation."""
    import lmi.proofs.certificate as lc
    pr, des = small
    for basis, expected in (("consensus block", 1), ("original", len(lc.INFLATION_LADDER))):
        calls = []

        def fake(*a, basis=basis, **k):
            calls.append(a[3])
            return False, "fails", {"lmi_basis": basis}
        monkeypatch.setattr(lc, "certify", fake)
        c, ok, _, _ = lc.certify_inflated(pr, des, "test", 1e3, None, lambda c: None, -1)
        assert not ok and len(calls) == expected and c == calls[-1]


def test_a_common_codesign_stopped_at_its_budget_keeps_the_identity_point(paper):
    """The barrier stopped before its first centring: the common-T rung is the point
    restricted to T = I (its own proof, and the certificate's independent one), said to be
    restricted, and its own threshold is found with T_j = I."""
    from lmi.proofs.certificate import rung_proof
    from lmi.ladder import LadderContext, LadderSettings
    from lmi.ladder.rungs import codesign_rung
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    th = stability_threshold(pr, d)
    ctx = LadderContext(pr, d, LadderSettings(codesign_gflop=1e-9, codesign_solver="barrier"),
                        th)
    r = codesign_rung(ctx, False)
    own, how = r.own_threshold.threshold, r.own_threshold.found_by
    assert r.certified and r.solver == "Riccati elimination", r.reason
    assert "work budget" in r.reason and all(np.array_equal(T, np.eye(pr.N)) for T in r.T_list)
    assert r.status is RungStatus.RESTRICTED and r.restriction == "T = I"
    assert r.point == "feasible: restricted to T = I"
    # the point is data: rewording the solver's message changes nothing
    assert r.but(solver_status="reworded", reason="reworded").point == r.point
    assert rung_proof(pr, d, r.chi, r.T_list, r.Y)[0].holds is True
    assert how == "spectral bisection" and own <= r.chi
    W = error_matrix(pr, d, own * (1 - 1e-4), r.T_list)
    assert np.linalg.eigvals(W).real.max() > 0
