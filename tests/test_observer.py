import numpy as np
import pytest
from scipy.integrate import solve_ivp

from ocp import minimal_psd_riccati, pattern_amplitude
from ocp.closed_loop import analyse_closed_loop
from ocp.observer import (design_observer, distributed_limit, distributed_loop_matrix,
                          error_matrix, full_closed_loop, local_rules_similarity_residual,
                          paper_chi_bound, simulate_distributed, stability_threshold)


@pytest.fixture(scope="module")
def solved():
    from scenarios import load_scenario
    sc = load_scenario("paper_3x3")
    pr = sc.problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    return sc, pr, ric, design_observer(pr, ric.P), analyse_closed_loop(pr, ric, sc.xbar0)


def test_derived_identities(solved):
    sc, pr, ric, d, cl = solved
    N, m = pr.N, pr.m
    # sum_j Lambda_j = -I  (because sum_j F_j C_j = F C and (11))
    np.testing.assert_allclose(sum(d.Lambda_list), -np.eye(N), atol=1e-10 * np.linalg.norm(d.T))
    # K (1_m (x) omega) = 0 for every omega
    Om = np.kron(np.ones((m, 1)), np.eye(N))
    assert np.linalg.norm(d.K_coupling @ Om) <= 1e-13 * np.linalg.norm(d.K_coupling)
    # Lyapunov (11) and the filter ARE: residuals relative to the solution
    assert d.checks["lyapunov_T_relative_residual"] < 1e-12
    assert d.checks["filter_are_relative_residual"] < 1e-12
    assert np.linalg.eigvalsh(d.T).min() > 0


def test_block_triangular_spectrum(solved):
    sc, pr, ric, d, cl = solved
    M = full_closed_loop(pr, d, 3211.0)
    W = error_matrix(pr, d, 3211.0)
    wm = np.sort_complex(np.linalg.eigvals(M))
    wu = np.sort_complex(np.concatenate([np.linalg.eigvals(cl.A_closed), np.linalg.eigvals(W)]))
    np.testing.assert_allclose(wm, wu, atol=1e-8 * np.abs(wu).max())


def test_local_rules_reproduce_error_dynamics(solved):
    sc, pr, ric, d, cl = solved
    for chi in (1.0, 3211.0):
        assert local_rules_similarity_residual(pr, d, chi) < 1e-14


def test_local_rule_simulation_by_radau_matches_theorem3(solved):
    # independent: integrate the stacked plant + observers built from (9)-(10) with Radau
    sc, pr, ric, d, cl = solved
    thr = stability_threshold(pr, d).threshold
    chi = 2.0 * thr
    S = distributed_loop_matrix(pr, d, chi)
    X0 = np.concatenate([sc.xbar0, sc.observer.xhat0.ravel()])
    W = error_matrix(pr, d, chi)
    T = 25.0 / min(-np.linalg.eigvals(W).real.max(), cl.slowest_rate)
    sol = solve_ivp(lambda t, x: S @ x, (0, T), X0, method="Radau", jac=S, rtol=1e-7, atol=1e-9)
    assert sol.success
    lim = distributed_limit(pr, d, cl.psi1_hat, chi, sc.xbar0, sc.observer.xhat0)
    p_radau = pattern_amplitude(sol.y[:pr.n, -1], pr.alpha)
    assert p_radau == pytest.approx(lim["coefficient"], rel=1e-6)
    t, xbar, e, status = simulate_distributed(pr, d, chi, sc.xbar0, sc.observer.xhat0, T, 3)
    assert status.startswith("ok, slow manifold")
    assert pattern_amplitude(xbar[-1, :pr.n], pr.alpha) == pytest.approx(p_radau, rel=1e-6)


def test_errors_decay_at_paper_chi_and_grow_below_threshold(solved):
    sc, pr, ric, d, cl = solved
    thr = stability_threshold(pr, d)
    assert thr.monotone and 1.0 < thr.threshold < 3211.0
    assert np.linalg.eigvals(error_matrix(pr, d, thr.threshold * 1.01)).real.max() < 0
    assert np.linalg.eigvals(error_matrix(pr, d, thr.threshold * 0.99)).real.max() > 0
    # below the threshold the estimation errors visibly grow (a wrong sign would not)
    t, xbar, e, _ = simulate_distributed(pr, d, 0.5 * thr.threshold, sc.xbar0,
                                         sc.observer.xhat0, 200.0, 5)
    assert np.linalg.norm(e[-1]) > 1e3 * np.linalg.norm(e[0])
    t, xbar, e, _ = simulate_distributed(pr, d, 3211.0, sc.xbar0, sc.observer.xhat0, 200.0, 5)
    assert np.linalg.norm(e[-1]) < 1e-8 * np.linalg.norm(e[0])


def test_paper_bound_is_sufficient(solved):
    # (16) must imply V' < 0: Phi - 2 chi (L1 (x) I) negative definite on the error space
    sc, pr, ric, d, cl = solved
    chi = paper_chi_bound(d) * 1.0001
    V = d.Phi - 2 * chi * np.kron(d.L1, np.eye(pr.N))   # V' = e^T V e, eq. (14)
    assert np.linalg.eigvalsh(V).max() < 0
    W = error_matrix(pr, d, chi)
    assert np.linalg.eigvals(W).real.max() < 0


def test_stiff_loop_modal_limit_matches_theorem3_and_the_raw_error_matrix_route(solved):
    """At chi = 1e6 (||W^|| ~ 1e8) the pencil-based modal simulation and the LU-based
    prediction agree; the prediction also agrees with a plain solve on W^ (eq. 26) itself."""
    sc, pr, ric, d, cl = solved
    chi = 1e6
    W = error_matrix(pr, d, chi)
    assert np.linalg.eigvals(W).real.max() < 0
    lim = distributed_limit(pr, d, cl.psi1_hat, chi, sc.xbar0, sc.observer.xhat0)
    e0 = (sc.observer.xhat0 - sc.xbar0[None, :]).ravel()
    p_raw = cl.psi1_hat @ sc.xbar0 + (d.K_hat.T @ cl.psi1_hat) @ np.linalg.solve(W, e0)
    assert lim["coefficient"] == pytest.approx(p_raw, rel=1e-6)
    assert lim["relative_accuracy"] < 1e-7
    rate = min(-np.linalg.eigvals(W).real.max(), cl.slowest_rate)
    t, xbar, e, status = simulate_distributed(pr, d, chi, sc.xbar0, sc.observer.xhat0,
                                              40.0 / rate, 3)
    assert status.startswith("ok")
    assert pattern_amplitude(xbar[-1, :pr.n], pr.alpha) == pytest.approx(lim["coefficient"],
                                                                          rel=1e-7)


def test_slow_manifold_form_follows_the_qz_form(solved):
    """Where the fast part has died out by the first sample (chi = 1e6, ||W^|| ~ 1e8) the
    slow-manifold form (the split and one Sylvester equation, no eigen-decomposition of
    order mN) runs and its trajectory is the QZ form's, sample by sample; just above the
    threshold the fast part is alive at the first of 401 samples, so QZ runs."""
    sc, pr, ric, d, cl = solved
    chi = 1e6
    rate = min(-np.linalg.eigvals(error_matrix(pr, d, chi)).real.max(), cl.slowest_rate)
    args = (pr, d, chi, sc.xbar0, sc.observer.xhat0, 40.0 / rate, 401)
    t, xs, es, status = simulate_distributed(*args)
    assert status.startswith("ok, slow manifold")
    _, xq, eq, status_q = simulate_distributed(*args, form="qz")
    assert status_q.startswith("ok, QZ")
    np.testing.assert_allclose(xs, xq, atol=1e-9 * np.abs(xq).max())
    np.testing.assert_allclose(es, eq, atol=1e-9 * np.abs(eq).max())
    chi = 2.0 * stability_threshold(pr, d).threshold
    status = simulate_distributed(pr, d, chi, sc.xbar0, sc.observer.xhat0, 100.0, 401)[3]
    assert status.startswith("ok, QZ")
    with pytest.raises(ValueError, match="form must be"):
        simulate_distributed(pr, d, chi, sc.xbar0, sc.observer.xhat0, 1.0, 3, form="modal")


def test_threshold_when_W0_is_marginal():
    # found by the random-graph property test: W(0) has an exact zero eigenvalue that only the
    # coupling moves, so every chi > 0 stabilises; the scan used to crash on an empty list
    from ocp import PatternProblem, edge_graph, minimal_psd_riccati
    pr = PatternProblem(edge_graph(4, [(0, 1), (0, 2), (1, 3), (2, 3)]),
                        np.array([-1., -1., -1., 1.]), [1, 2, 3], 0.0, 0.5)
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    th = stability_threshold(pr, d)
    assert th.marginal_at_zero and th.monotone
    assert 0 < th.threshold <= 1e-6 * 1e-3    # the absolute floor tol * chi_min
    for c in (1e-6, 1e-2, 1.0):
        assert np.linalg.eigvals(error_matrix(pr, d, c)).real.max() < 0


def test_eigenvalue_condition_by_inverse_iteration_matches_full_eigenvectors(rng):
    import scipy.linalg as sla
    from ocp.linalg import eigenvalue_condition
    A = rng.normal(size=(30, 30)) + np.triu(rng.normal(size=(30, 30)) * 5, 1)   # non-normal
    w, vl, vr = sla.eig(A, left=True, right=True)
    for i in (int(np.argmax(w.real)), int(np.argmin(np.abs(w)))):
        kappa = 1.0 / abs(vl[:, i].conj() @ vr[:, i])
        assert eigenvalue_condition(A, w[i]) == pytest.approx(kappa, rel=1e-6)


@pytest.mark.parametrize("multiplicity", [1, 60])
def test_the_2_norm_is_the_constructed_largest_singular_value(rng, multiplicity):
    """||U diag(s) V^T||_2 = max(s), with the largest singular value repeated as L_1 (x) I
    repeats L_1's eigenvalues (where Lanczos can stall at working precision)."""
    from ocp.linalg import norm_2
    n = 300
    U, _ = np.linalg.qr(rng.normal(size=(n, n)))
    V, _ = np.linalg.qr(rng.normal(size=(n, n)))
    s = np.sort(rng.uniform(0.0, 1.0, n))[::-1] * 1e8
    s[:multiplicity] = 3e8
    s[multiplicity:multiplicity + 5] = 3e8 * (1 - 1e-9)   # a near-multiple just below
    assert norm_2((U * s) @ V.T) == pytest.approx(3e8, rel=1e-13)


def test_threshold_rounding_band_brackets_the_undecided_signs(paper):
    """Outside the reported band the abscissa's sign is decided (above its eigenvalue level),
    with the sign bisection found: unstable below, stable above."""
    from ocp.linalg import eigenvalue_level
    from ocp.observer import error_matrix, stability_threshold
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    th = stability_threshold(pr, d)
    band = th.rounding_band_relative
    assert band is not None and 0 < band < 1e-6
    for sign in (+1, -1):
        W = error_matrix(pr, d, th.threshold * (1 + sign * 100 * band))
        w = np.linalg.eigvals(W)
        i = int(np.argmax(w.real))
        assert -sign * w[i].real > eigenvalue_level(W, w[i])


class _NoisyCrossing:
    """abscissa(chi) = s (c* - chi) + rounding noise of size ``level``: a constructed crossing
    whose sign is decided only outside the band |chi - c*| <= level / s."""

    def __init__(self, cstar, slope, level, seed):
        self.cstar, self.slope, self.level = cstar, slope, level
        self.rng = np.random.default_rng(seed)
        self.evaluations = 0

    def abscissa(self, c):
        self.evaluations += 1
        return self.slope * (self.cstar - c) + self.level * self.rng.uniform(-1, 1)

    def __call__(self, c):
        return self.abscissa(c), self.level


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_threshold_bisection_stops_at_its_rounding_band(seed):
    from ocp.observer.threshold import _bisect_crossing
    cstar, slope, level = 8.5e6, 1e-7, 1e-3          # band +-1e4 around c*, 1.2e-3 relative
    sa = _NoisyCrossing(cstar, slope, level, seed)
    hi = _bisect_crossing(sa, 1e6, 1e7, 1e-6, 1e-3)
    band = level / slope
    assert abs(hi - cstar) <= 3 * band               # the crossing, to its band
    assert sa.evaluations < 30                        # a 1e-6 bisection would need ~40
    # without noise the same search goes to its tolerance
    exact = _NoisyCrossing(cstar, slope, 0.0, seed)
    assert _bisect_crossing(exact, 1e6, 1e7, 1e-6, 1e-3) == pytest.approx(cstar, rel=2e-6)


class _Crossing:
    """abscissa(chi) = slope (c* - chi) with a rounding level ``level * chi``: like W^(chi),
    whose norm, and so its eigenvalues' rounding, grows with chi."""

    def __init__(self, cstar, slope, level):
        self.cstar, self.slope, self.level, self.evaluations = cstar, slope, level, 0

    def abscissa(self, c):
        self.evaluations += 1
        return self.slope * (self.cstar - c)

    def __call__(self, c):
        return self.abscissa(c), self.level * c

    # one reading: W^(chi) itself
    full, full_abscissa = __call__, abscissa

    def split_instead(self, c):
        return None     # no slow subsystem

    @property
    def full_evaluations(self):
        return self.evaluations


def _threshold_of(monkeypatch, oracle, ceiling, scan="up"):
    from types import SimpleNamespace
    from ocp.observer import threshold
    monkeypatch.setattr(threshold, "_AbscissaOracle", lambda problem, design, T_list, eager: oracle)
    # the scan and its bisection alone: a synthetic oracle has no slow subsystem
    monkeypatch.setattr(threshold, "_slow_subsystem_crossing", lambda *args: {})
    return threshold.stability_threshold(None, SimpleNamespace(lambda2=1.0), ceiling=ceiling,
                                         scan=scan)


class _Window(_Crossing):
    """Stable on (lo, hi) and above c*, unstable elsewhere: a non-monotone W^(chi)."""

    def __init__(self, lo, hi, cstar):
        super().__init__(cstar, 1.0, 1e-16)
        self.window = (lo, hi)

    def abscissa(self, c):
        self.evaluations += 1
        lo, hi = self.window
        return -1.0 if lo < c < hi or c > self.cstar else 1.0


@pytest.mark.parametrize("cstar", [3.7e4, 2.2e10])
def test_the_downward_scan_finds_the_upward_scans_threshold_in_fewer_evaluations(
        monkeypatch, cstar):
    # a ceiling a little above the crossing, as a co-design's certified chi is
    up_oracle, down_oracle = _Crossing(cstar, 1.0, 1e-16), _Crossing(cstar, 1.0, 1e-16)
    up = _threshold_of(monkeypatch, up_oracle, 30 * cstar)
    down = _threshold_of(monkeypatch, down_oracle, 30 * cstar, scan="down")
    assert down.status == up.status == "ok" and down.monotone is None
    # the crossing itself (c* is where the abscissa changes sign), to the bisection's 1e-6
    assert down.threshold == pytest.approx(cstar, rel=2e-6) and down.threshold >= cstar
    assert down_oracle.evaluations < up_oracle.evaluations


def test_the_downward_scan_locates_the_stable_interval_that_holds_the_ceiling(monkeypatch):
    # stable on (0.5, 2) and above 30: the upward scan reports both intervals, the
    # downward one the upper, whose lower end is the same threshold
    up = _threshold_of(monkeypatch, _Window(0.5, 2.0, 30.0), 1e3)
    down = _threshold_of(monkeypatch, _Window(0.5, 2.0, 30.0), 1e3, scan="down")
    assert len(up.intervals) == 2 and up.monotone is False
    assert len(down.intervals) == 1
    assert down.threshold == pytest.approx(up.threshold, rel=1e-12)
    assert down.threshold == pytest.approx(30.0, rel=2e-6)


@pytest.mark.parametrize("window", [None, (0.5, 2.0)])
def test_the_survey_below_a_downward_scan_gives_the_upward_scans_intervals(monkeypatch, window):
    """The downward scan and the readings below its crossing, put together, report what the
    upward scan alone reports: every stable interval and whether there is only one."""
    from types import SimpleNamespace
    from ocp.observer import threshold
    oracle = (lambda: _Window(*window, 30.0)) if window else (lambda: _Crossing(30.0, 1.0, 1e-16))
    up = _threshold_of(monkeypatch, oracle(), 1e3)
    down = _threshold_of(monkeypatch, oracle(), 1e3, scan="down")
    survey_oracle = oracle()
    monkeypatch.setattr(threshold, "_AbscissaOracle",
                        lambda problem, design, T_list, eager=False: survey_oracle)
    survey = threshold.threshold_survey(None, SimpleNamespace(lambda2=1.0), down)
    both = threshold.with_survey(down, survey)
    assert both.threshold == pytest.approx(up.threshold, rel=1e-12)
    assert both.monotone is up.monotone is (window is None)
    assert len(both.intervals) == len(up.intervals)
    for (a, b), (c, d) in zip(both.intervals[:-1], up.intervals[:-1]):
        assert a == pytest.approx(c, rel=1e-12) and b == d
    assert survey_oracle.evaluations > 0 and down.scanned_from is not None


class _HiddenTop(_Crossing):
    """A crossing at c*, decided everywhere except above ``hide``, where rounding hides the
    sign (chi ||M|| dwarfing W(0), as at a co-design's certified chi far above its crossing)."""

    def __init__(self, cstar, hide):
        super().__init__(cstar, 1.0, 0.0)
        self.hide = hide

    def __call__(self, c):
        return self.abscissa(c), (np.inf if c > self.hide else 0.0)


def test_the_downward_scan_passes_over_a_ceiling_that_rounding_hides(monkeypatch):
    # the upward scan stops where rounding hides the sign (1e12) and reports the crossing
    # below; the downward one passes over the hidden top and finds the same crossing
    up = _threshold_of(monkeypatch, _HiddenTop(8.8e8, 1e12), 1e16)
    down = _threshold_of(monkeypatch, _HiddenTop(8.8e8, 1e12), 1e16, scan="down")
    assert up.status == down.status == "ok"
    assert down.threshold == pytest.approx(up.threshold, rel=1e-12)
    assert down.threshold == pytest.approx(8.8e8, rel=2e-6)
    # a crossing inside the hidden range is not located: undecided, bracketed by the first
    # decided chi (not stable) and the ceiling
    th = _threshold_of(monkeypatch, _HiddenTop(3e13, 1e12), 1e16, scan="down")
    assert th.status == "undecided" and th.threshold is None
    assert th.bracket == [pytest.approx(1e12), 1e16]


def test_the_downward_scan_is_undecided_where_rounding_stops_it_and_fails_at_an_unstable_ceiling(
        monkeypatch):
    # decided stable at 1e10 and above, within the rounding level at the crossing 1e9: the
    # refinements below 1e10 read stable only, and bring the bracket's top down to the
    # lowest of them (1e9 (1e10 / 1e9)^(1/16))
    th = _threshold_of(monkeypatch, _Crossing(1e9, 1e-9, 1e-11), 1e12, scan="down")
    assert th.status == "undecided" and th.threshold is None
    assert th.bracket == [0.0, pytest.approx(1e9 * 10 ** (1 / 16))]
    assert "not decided" in th.reason
    th = _threshold_of(monkeypatch, _Crossing(1e12, 1e-12, 1e-16), 1e6, scan="down")
    assert th.status == "failed" and "proves it Hurwitz" in th.reason


class _HiddenBelow(_Crossing):
    """A crossing at c*, whose readings are undecided below ``hide`` (< c*): the slow
    subsystem's level, which falls as chi grows."""

    def __init__(self, cstar, hide):
        super().__init__(cstar, 1.0, 0.0)
        self.hide = hide

    def __call__(self, c):
        return self.abscissa(c), (np.inf if c < self.hide else 0.0)


def test_the_downward_scan_refines_an_undecided_chi_below_a_stable_one(monkeypatch):
    # stable at 1e10, undecided at 1e9: the geometric midpoints 3.2e9 (stable) and 1.8e9
    # (unstable, decided above 1.5e9) bracket the crossing, which the bisection then
    # locates within the readings' reach
    oracle = _HiddenBelow(2.2e9, 1.5e9)
    th = _threshold_of(monkeypatch, oracle, 1e12, scan="down")
    assert th.status == "ok"
    assert th.threshold == pytest.approx(2.2e9, rel=2e-6) and th.threshold >= 2.2e9
    # out of the refinements' reach (hidden up to 0.99 c*), it stays undecided
    th = _threshold_of(monkeypatch, _HiddenBelow(2.2e9, 0.99 * 2.2e9), 1e12, scan="down")
    assert th.status == "undecided"


def test_threshold_is_undecided_with_its_bracket_where_rounding_stops_the_scan(monkeypatch):
    # decided not stable up to 1e8, within the rounding level from 1e9, proven stable above 5e9
    th = _threshold_of(monkeypatch, _Crossing(1e9, 1e-9, 1e-9), 5e9)
    assert th.status == "undecided" and th.threshold is None
    assert th.bracket == [pytest.approx(1e8), 5e9]
    assert "not decided" in th.reason and "not Hurwitz for any" not in th.reason


class _SplitCrossing(_Crossing):
    """W^(chi)'s own reading undecided from ``hidden`` up (its rounding level grows with chi),
    the slow subsystem's decided there (a level independent of chi)."""

    def __init__(self, cstar, hidden):
        super().__init__(cstar, 1.0, 1e-16)
        self.hidden, self.split = hidden, False

    def __call__(self, c):
        if self.split:
            return self.abscissa(c), 1e-9
        return self.abscissa(c), (abs(self.abscissa(c)) + 1.0 if c >= self.hidden else 1e-9)

    def split_instead(self, c):
        self.split = True
        return self(c)


def test_where_rounding_hides_w_the_slow_subsystem_carries_the_scan_on(monkeypatch):
    """Undecided from 1e9 on in W^(chi)'s own eigenvalues, decided on the slow subsystem: the
    scan goes on there and finds the crossing at 3.7e11 below the ceiling."""
    th = _threshold_of(monkeypatch, _SplitCrossing(3.7e11, 1e9), 1e13)
    assert th.status == "ok" and th.threshold == pytest.approx(3.7e11, rel=1e-5)
    th = _threshold_of(monkeypatch, _Crossing(3.7e11, 1.0, 1.0), 1e13)
    assert th.status == "undecided"


def test_a_threshold_far_above_1e8_is_found_below_its_ceiling(monkeypatch):
    """The scan climbs to the ceiling that the problem proves (here 1e12), not to a fixed
    1e8: a crossing at 3.7e10, decided above its rounding level, is bisected."""
    th = _threshold_of(monkeypatch, _Crossing(3.7e10, 1.0, 1e-16), 1e12)
    assert th.status == "ok" and th.threshold == pytest.approx(3.7e10, rel=1e-5)
    assert th.threshold >= 3.7e10 and th.scanned_to <= 1e12


def test_threshold_fails_where_the_ceiling_is_decided_unstable(monkeypatch):
    th = _threshold_of(monkeypatch, _Crossing(1e12, 1e-12, 1e-16), 1e6)
    assert th.status == "failed" and th.threshold is None
    assert "proves it Hurwitz" in th.reason


def test_threshold_scan_is_capped_by_bound_16_and_needs_a_ceiling_for_other_T(paper):
    from ocp import InputError
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    th = stability_threshold(pr, d)
    assert th.status == "ok" and th.ceiling_from == "bound (16)"
    assert th.ceiling == paper_chi_bound(d)
    assert th.threshold < th.scanned_to <= th.ceiling
    # the ceiling itself is Hurwitz, as Theorem 2 says (an independent eigenvalue check)
    assert np.linalg.eigvals(error_matrix(pr, d, th.ceiling)).real.max() < 0
    with pytest.raises(InputError, match="ceiling"):
        stability_threshold(pr, d, [d.T] * pr.m)


def test_the_downward_scan_on_paper_3x3_with_T_I_matches_the_upward_one_and_the_spectrum(paper):
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    T_list = [np.eye(pr.N)] * pr.m
    up = stability_threshold(pr, d, T_list, ceiling=1e4)
    down = stability_threshold(pr, d, T_list, ceiling=1e4, scan="down")
    assert down.status == "ok" and down.evaluations < up.evaluations
    assert down.threshold == pytest.approx(up.threshold, rel=1e-10)
    # numpy's spectrum, on either side of the crossing
    thr = down.threshold
    assert np.linalg.eigvals(error_matrix(pr, d, thr * (1 + 1e-4), T_list)).real.max() < 0
    assert np.linalg.eigvals(error_matrix(pr, d, thr * (1 - 1e-4), T_list)).real.max() > 0
