import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from ocp import minimal_psd_riccati
from ocp.riccati_ode import finite_horizon_value, riccati_ode_radau
from ocp.assumptions import check_assumptions
from ocp.transcription import Collocation, FiniteHorizonOCP, MultipleShooting

from .strategies import pattern_problems


@pytest.fixture(scope="module")
def paper_solved():
    from scenarios import load_scenario
    sc = load_scenario("paper_3x3")
    pr = sc.problem
    return sc, pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)


@pytest.mark.parametrize("Tf", [0.5, 3.0, 12.0])
def test_riccati_ode_closed_form_against_radau(paper_solved, Tf):
    sc, pr, ric = paper_solved
    P, ok = riccati_ode_radau(pr, Tf)
    assert ok
    J_radau = 0.5 * sc.xbar0 @ P @ sc.xbar0
    assert finite_horizon_value(pr, ric.P, sc.xbar0, Tf) == pytest.approx(J_radau, rel=1e-9)


@pytest.mark.parametrize("Tf", [0.5, 3.0, 12.0])
def test_riccati_ode_hamiltonian_steps_against_radau(paper_solved, Tf):
    """The exact Hamiltonian steps (no P^-) against the stiff integration, and the reference
    that chooses between them and the closed form."""
    from ocp.riccati_ode import finite_horizon_reference, riccati_ode_hamiltonian
    sc, pr, ric = paper_solved
    P_rad, ok = riccati_ode_radau(pr, Tf)
    assert ok
    P_h, n = riccati_ode_hamiltonian(pr, Tf)
    assert n >= Tf * np.linalg.norm(pr.Abar, 1)
    np.testing.assert_allclose(P_h, P_rad, rtol=0, atol=1e-8 * np.abs(P_rad).max())
    ref = finite_horizon_reference(pr, ric.P, sc.xbar0, Tf)
    assert ref.method == "closed_form" and ref.spread < 1e-10
    assert ref.cost == pytest.approx(0.5 * sc.xbar0 @ P_rad @ sc.xbar0, rel=1e-9)


def test_reference_falls_back_to_the_closed_form_when_the_steps_fail(paper_solved, monkeypatch):
    import ocp.riccati_ode as ro
    sc, pr, ric = paper_solved

    def singular(*args, **kwargs):
        raise np.linalg.LinAlgError("Singular matrix")
    monkeypatch.setattr(ro, "riccati_ode_hamiltonian", singular)
    ref = ro.finite_horizon_reference(pr, ric.P, sc.xbar0, 2.0)
    assert ref.method == "closed_form" and np.isnan(ref.spread) and np.isnan(ref.hamiltonian)
    assert ref.cost == ref.closed_form == pytest.approx(
        0.5 * sc.xbar0 @ ro.riccati_ode_closed_form(pr, ric.P, 2.0) @ sc.xbar0, rel=1e-15)


def test_J_T_increases_to_J_inf(paper_solved):
    sc, pr, ric = paper_solved
    J_inf = 0.5 * sc.xbar0 @ ric.P @ sc.xbar0
    Js = [finite_horizon_value(pr, ric.P, sc.xbar0, T) for T in (1, 2, 5, 10, 20, 60)]
    assert all(b >= a for a, b in zip(Js, Js[1:]))
    assert Js[-1] <= J_inf * (1 + 1e-13)
    assert Js[-1] == pytest.approx(J_inf, rel=1e-10)


@pytest.mark.parametrize("solver", ["hpipm", "ipopt", "osqp", "kkt-qr", "fatrop", "riccati"])
def test_shooting_solvers_agree_and_converge_h2(paper_solved, solver):
    sc, pr, ric = paper_solved
    Tf = 2.0
    J_T = finite_horizon_value(pr, ric.P, sc.xbar0, Tf)
    fh = FiniteHorizonOCP(pr, sc.xbar0, Tf)
    gaps = []
    for K in (40, 80):
        r = fh.solve(MultipleShooting(K), solver)
        assert r.success, r.status
        assert r.dynamics_violation < 1e-10
        gaps.append((r.cost - J_T) / J_T)
    # ZOH restricts v, so the transcription's optimum is above J_T, with error ~ h^2
    assert gaps[0] > gaps[1] > 0
    assert np.log2(gaps[0] / gaps[1]) == pytest.approx(2.0, abs=0.15)


def test_collocation_converges_at_radau_order(paper_solved):
    sc, pr, ric = paper_solved
    Tf = 2.0
    J_T = finite_horizon_value(pr, ric.P, sc.xbar0, Tf)
    fh = FiniteHorizonOCP(pr, sc.xbar0, Tf)
    errs = []
    for K in (8, 16):
        r = fh.solve(Collocation(K, 2, "radau"), "hpipm")
        assert r.success, r.status
        errs.append(abs(r.cost - J_T) / J_T)
    # Radau IIA with 2 points: order 2d - 1 = 3
    assert np.log2(errs[0] / errs[1]) == pytest.approx(3.0, abs=0.5)


@pytest.mark.parametrize("solver", ["fatrop", "hpipm"])
@pytest.mark.parametrize("scheme, degree", [("radau", 3), ("legendre", 2)])
def test_structured_solvers_on_collocation_match_the_kkt_solve(paper_solved, scheme, degree,
                                                               solver):
    """fatrop needs stage-ordered rows with x_{k+1} - F(x_k, u_k) gaps; HPIPM gets the QP with
    its collocation rows eliminated per stage, and the point and multipliers it maps back are
    checked on the full QP. The exact KKT solve (sparse QR, no iterations) is the independent
    reference for the same QP."""
    sc, pr, ric = paper_solved
    fh = FiniteHorizonOCP(pr, sc.xbar0, 2.0)
    ref = fh.solve(Collocation(10, degree, scheme), "kkt-qr")
    r = fh.solve(Collocation(10, degree, scheme), solver)
    assert r.success and ref.success, (r.status, ref.status)
    assert r.cost == pytest.approx(ref.cost, rel=1e-10)
    assert np.abs(r.v - ref.v).max() <= 1e-7 * np.abs(ref.v).max()
    # the full QP's stationarity (collocation multipliers included) and dynamics
    assert r.extra["stationarity"] < 1e-8 and r.dynamics_violation < 1e-10


@pytest.mark.parametrize("method", [Collocation(12, 3, "radau"), Collocation(12, 2, "legendre"),
                                    MultipleShooting(30, tuple(np.linspace(0, 1, 31) ** 1.7))])
def test_riccati_recursion_matches_the_sparse_qr_kkt_solve(paper_solved, method):
    """The stage-wise recursion (stage constraints condensed, multipliers recovered) against
    CasADi's sparse QR on the assembled KKT system: same point, and both are stationary."""
    sc, pr, ric = paper_solved
    fh = FiniteHorizonOCP(pr, sc.xbar0, 3.0)
    ref = fh.solve(method, "kkt-qr")
    r = fh.solve(method, "riccati")
    assert r.success and ref.success, (r.status, ref.status)
    assert r.cost == pytest.approx(ref.cost, rel=1e-11)
    assert np.abs(r.v - ref.v).max() <= 1e-8 * np.abs(ref.v).max()
    assert np.abs(r.x - ref.x).max() <= 1e-8 * np.abs(ref.x).max()
    assert r.extra["stationarity"] < 1e-9 and r.dynamics_violation < 1e-12


@settings(max_examples=15, deadline=None)
@given(pattern_problems(max_n=6), st.integers(2, 12))
def test_riccati_recursion_on_random_graphs_matches_the_closed_form_limit(pr, K):
    """On random pattern problems the recursion's optimum on a fine graded shooting mesh lies
    above the Riccati ODE's J_T (closed form) and approaches it at O(h^2)."""
    d = check_assumptions(pr)
    assume(d["controllable"].holds and d["observable"].holds)
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    x0 = np.random.default_rng(pr.n + K).uniform(-5, 5, pr.N)
    J_T = finite_horizon_value(pr, ric.P, x0, 1.0)
    assume(J_T > 1e-6)
    fh = FiniteHorizonOCP(pr, x0, 1.0)
    gaps = []
    for k in (8 * K, 16 * K):
        r = fh.solve(MultipleShooting(k), "riccati")
        assert r.success, r.status
        gaps.append((r.cost - J_T) / J_T)
    assert gaps[0] >= gaps[1] >= -1e-12
    if gaps[1] > 1e-9:
        assert np.log2(gaps[0] / gaps[1]) == pytest.approx(2.0, abs=0.3)


def test_riccati_solver_rejects_options(paper_solved):
    sc, pr, ric = paper_solved
    fh = FiniteHorizonOCP(pr, sc.xbar0, 1.0)
    with pytest.raises(ValueError, match="takes no options"):
        fh.solve(MultipleShooting(4), "riccati", {"tol": 1e-3})


def test_failed_solver_is_a_failed_row(paper_solved):
    sc, pr, ric = paper_solved
    fh = FiniteHorizonOCP(pr, sc.xbar0, 2.0)
    r = fh.solve(MultipleShooting(20), "ipopt", {"ipopt": {"max_iter": 0}})
    assert not r.success and r.cost is None


def test_perturbations_of_the_optimum_never_lower_the_cost(paper_solved):
    from ocp.optimality import perturbation_check
    sc, pr, ric = paper_solved
    fh = FiniteHorizonOCP(pr, sc.xbar0, 2.0)
    r = fh.solve(MultipleShooting(40), "hpipm")
    worst = perturbation_check(fh, r, np.random.default_rng(3), n_trials=6)
    assert worst is not None and worst >= -1e-12


def test_graded_shooting_mesh_meets_the_target_with_few_intervals(paper_solved):
    """A mesh graded to |v'|^(2/3) reaches 1e-6 against the Riccati ODE (independent) at T_f = 5,
    where the uniform mesh needs ~5000 intervals (C h^2 with C fitted below)."""
    from ocp.optimality import graded_shooting_mesh
    sc, pr, ric = paper_solved
    Tf = 5.0
    J_T = finite_horizon_value(pr, ric.P, sc.xbar0, Tf)
    fh = FiniteHorizonOCP(pr, sc.xbar0, Tf)
    r = fh.solve(MultipleShooting(50), "ipopt")
    gap = (r.cost - J_T) / J_T
    assert gap > 1e-3
    meth = graded_shooting_mesh(r, gap, 0.5e-6, 8000)
    rg = fh.solve(meth, "ipopt")
    assert rg.success
    assert 0 <= (rg.cost - J_T) / J_T <= 1e-6          # a transcription cannot beat the optimum
    uniform_needed = 50 * np.sqrt(gap / 1e-6)
    assert meth.intervals < uniform_needed / 2
    h = np.diff(rg.t_x)
    assert h.min() < 0.2 * h.max()                       # graded: fine at t = 0 and t = T_f
    assert np.argmin(h) in (0, len(h) - 1) or h[0] < np.median(h)


def test_equidistributed_grid_properties():
    from ocp.transcription import equidistributed_grid
    t = np.linspace(0.0, 3.0, 301)
    g = np.array(equidistributed_grid(t, np.exp(-t), 40))
    assert g[0] == 0.0 and g[-1] == 1.0 and np.all(np.diff(g) > 0)
    # every interval carries the same share of int exp(-t): closed form 1 - exp(-3)
    tk = 3.0 * g
    shares = np.exp(-tk[:-1]) - np.exp(-tk[1:])
    assert np.allclose(shares, (1 - np.exp(-3.0)) / 40, rtol=1e-3)
    with pytest.raises(ValueError):
        MultipleShooting(3, (0.0, 0.5, 0.4, 1.0)).breakpoints(1.0)
    # uniform runs: same count and ends, steps constant within a run, neighbouring runs within
    # the tolerance of the equidistributed steps they replace
    gu = np.array(equidistributed_grid(t, np.exp(-t), 400, step_tolerance=0.05))
    g0 = np.array(equidistributed_grid(t, np.exp(-t), 400))
    assert len(gu) == 401 and gu[0] == 0.0 and gu[-1] == 1.0 and np.all(np.diff(gu) > 0)
    hu, h0 = np.diff(gu), np.diff(g0)
    assert np.all(hu / h0 <= 1.05 + 1e-12) and np.all(h0 / hu <= 1.05 + 1e-12)
    runs = np.unique(np.round(hu / (8 * np.finfo(float).eps)))
    assert len(runs) < 80     # ln(e^3) / ln(1.05) = 61 runs expected, against 400 steps


def test_gap_to_J_inf_decays_at_twice_the_slowest_rate(paper_solved):
    """J_inf - J_T ~ exp(-2 sigma T) far out (sigma from the closed-loop spectrum)."""
    from ocp.closed_loop import analyse_closed_loop
    from ocp.optimality import asymptotic_decay_rate
    sc, pr, ric = paper_solved
    cl = analyse_closed_loop(pr, ric, sc.xbar0)
    J_inf = 0.5 * sc.xbar0 @ ric.P @ sc.xbar0
    out = asymptotic_decay_rate(pr, ric.P, sc.xbar0, J_inf, cl.slowest_rate)
    assert out["rate"] == pytest.approx(2 * cl.slowest_rate, rel=1e-2)


def test_a_reused_conic_solver_gives_what_a_fresh_one_gives(paper_solved):
    """The conic solver is built once per sparsity pattern; reusing it for another horizon's
    data gives the same point as building it anew (and as the Riccati recursion)."""
    import ocp.transcription as tr
    sc, pr, ric = paper_solved
    fresh, reused = [], []
    for Tf in (5.0, 10.0):
        tr.clear_conic_cache()
        fresh.append(FiniteHorizonOCP(pr, sc.xbar0, Tf).solve(Collocation(30, 3, "radau"), "hpipm"))
    tr.clear_conic_cache()
    for Tf in (5.0, 10.0):
        reused.append(FiniteHorizonOCP(pr, sc.xbar0, Tf).solve(Collocation(30, 3, "radau"), "hpipm"))
    assert reused[1].seconds_setup < fresh[1].seconds_setup
    for a, b in zip(fresh, reused):
        assert a.success and b.success and a.cost == b.cost
    rr = FiniteHorizonOCP(pr, sc.xbar0, 10.0).solve(Collocation(30, 3, "radau"), "riccati")
    assert reused[1].cost == pytest.approx(rr.cost, rel=1e-10)


@pytest.mark.parametrize("method", [MultipleShooting(30),
                                    MultipleShooting(30, tuple(np.linspace(0, 1, 31) ** 1.7)),
                                    Collocation(12, 3, "radau"), Collocation(12, 2, "legendre")])
def test_stage_wise_products_match_the_assembled_matrices(paper_solved, method):
    """The checks and the recursion's refinement use H, A, A' (and |H|, |A|) stage by stage;
    the assembled sparse matrices are the independent reference."""
    sc, pr, ric = paper_solved
    qp = FiniteHorizonOCP(pr, sc.xbar0, 5.0).transcribe(method)
    rng = np.random.default_rng(7)
    w, lam = rng.normal(size=qp.nw), rng.normal(size=qp.nrow)
    H, A = qp.H, qp.A
    for which, M, v in (("H", H, w), ("A", A, w), ("AT", A.T, lam)):
        ref = M @ v
        assert np.abs(qp.dot(which, v) - ref).max() <= 1e-14 * np.abs(ref).max()
        ref_abs = abs(M) @ np.abs(v)
        assert np.abs(qp.dot(which, np.abs(v), True) - ref_abs).max() <= 1e-14 * ref_abs.max()
