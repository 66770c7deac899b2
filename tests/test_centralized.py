import numpy as np
import pytest
from hypothesis import assume, given

from ocp import minimal_psd_riccati, pattern_amplitude
from ocp.assumptions import check_assumptions
from ocp.closed_loop import analyse_closed_loop
from ocp.simulation import simulate_centralized

from .strategies import pattern_problems


def test_paper_cost_and_limit_by_two_integrators(paper):
    pr, x0 = paper.problem, paper.xbar0
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    cl = analyse_closed_loop(pr, ric, x0, p0=paper.p0)
    T = 60 / cl.slowest_rate
    ex = simulate_centralized(pr, ric.P, x0, T, method="expm")
    iv = simulate_centralized(pr, ric.P, x0, T, method="radau")
    J = 0.5 * x0 @ ric.P @ x0
    # the cost of the feedback accumulated by simulation converges to 1/2 xbar0' P- xbar0
    assert ex.cost[-1] == pytest.approx(J, rel=1e-9)
    assert iv.cost[-1] == pytest.approx(J, rel=1e-8)
    # Theorem 1: the long-run state is (psi_hat' xbar0) psi_1
    np.testing.assert_allclose(ex.x[-1], cl.xbar_limit, rtol=1e-8, atol=1e-8 * np.abs(x0).max())
    p_sim = pattern_amplitude(iv.x[-1, :pr.n], pr.alpha)
    assert p_sim == pytest.approx(cl.p_predicted, rel=1e-6)
    assert cl.in_U1


def test_left_eigenvector_against_svd(paper):
    pr = paper.problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    cl = analyse_closed_loop(pr, ric, paper.xbar0)
    u = np.linalg.svd(cl.A_closed)[0][:, -1]
    np.testing.assert_allclose(cl.psi1_hat, u / (u @ pr.psi1), rtol=1e-9, atol=1e-12)
    assert cl.psi1_hat @ pr.psi1 == pytest.approx(1.0, abs=1e-14)


def test_cost_is_optimal_against_perturbed_gains(paper):
    # any other stabilising-to-the-pattern linear feedback costs more from the same state
    pr, x0 = paper.problem, paper.xbar0
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    J = 0.5 * x0 @ ric.P @ x0
    rng = np.random.default_rng(5)
    from ocp.simulation import simulate_linear
    for _ in range(5):
        K = ric.gain * (1 + 0.05 * rng.normal(size=ric.gain.shape))
        Acl = pr.Abar - pr.Bbar @ K
        M = pr.Qbar + K.T @ pr.R @ K
        tr = simulate_linear(Acl, x0, 200.0, M, method="expm")
        assert tr.cost[-1] >= J * (1 - 1e-10)


@given(pattern_problems(max_n=7))
def test_random_graph_limit_matches_simulation(pr):
    d = check_assumptions(pr)
    assume(d["controllable"].holds and d["observable"].holds)
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    x0 = np.random.default_rng(pr.n).uniform(-5, 5, pr.N)
    cl = analyse_closed_loop(pr, ric, x0)
    assume(cl.slowest_rate > 1e-2)
    tr = simulate_centralized(pr, ric.P, x0, 50 / cl.slowest_rate, method="expm", n_points=3)
    scale = np.abs(x0).max() + np.abs(cl.xbar_limit).max()
    np.testing.assert_allclose(tr.x[-1], cl.xbar_limit, atol=1e-7 * scale)


@pytest.mark.parametrize("r", [0.5, 1.0, 2.0, 3.0])
def test_the_cross_check_agrees_with_the_modal_solution_at_a_bounded_cost(paper, r):
    """The core section's cross-check (one block exponential) against the modal solution and
    Theorem 1's limit, for every control weight r; its work is a count of matrix products
    fixed by ||A~|| T, so it cannot run to a cap whatever r does to the loop's stiffness."""
    import dataclasses

    from scenarios.sections import core_section
    sc = dataclasses.replace(paper, problem=dataclasses.replace(paper.problem, r=r))
    core = core_section(sc)
    c = core.centralized
    assert c.status == "ok" and c.cross_check["status"] == "ok"
    assert c.cost_simulated_expm == pytest.approx(c.cost_simulated, rel=1e-10)
    assert c.cost_simulated_expm == pytest.approx(c.cost_analytic, rel=1e-9)
    assert c.p_simulated_expm == pytest.approx(c.p_predicted, rel=1e-9)
    # one exponential and two products per doubling, ||D^-1 A~ D||_1 T <= 2^30 doublings
    assert c.cross_check["matrix_products"] <= 61


def _arb_left_null_coefficient(At, psi1, x0, prec=256):
    """psi_hat^T x0 from the bordered system [At^T psi1; psi1^T 0] in ball arithmetic
    (python-flint), on the same floating-point At: an independent path, every rounding
    enclosed."""
    from flint import arb, arb_mat, ctx
    N = At.shape[0]
    K = np.zeros((N + 1, N + 1))
    K[:N, :N], K[:N, N], K[N, :N] = At.T, psi1, psi1
    old, ctx.prec = ctx.prec, prec
    try:
        sol = arb_mat(K.tolist()).solve(arb_mat([[0.0]] * N + [[1.0]]))
        c = sum((sol[i, 0] * arb(float(x0[i])) for i in range(N)), arb(0))
        assert c.rad() < 1e-30 * abs(c.mid())
        return float(c.mid())
    finally:
        ctx.prec = old


def test_stripes_15x15_limit_and_simulations_against_ball_arithmetic():
    """On the stripes grid at 15 x 15 the closed loop's eigenvectors have condition ~5e10,
    past the modal solution's limit. Theorem 1's limit there (psi_hat from the refined
    bordered solve) matches the ball-arithmetic solve of the same system, and both
    simulations (the balanced exponential stepped on the grid, and the endpoint in steps)
    reach it and J_inf to the accuracy such a loop allows in double."""
    from scenarios.loader import parse_scenario
    from scenarios.sections import core_section
    data = {"name": "stripes_15x15", "graph": {"kind": "grid", "rows": 15, "cols": 15},
            "pattern": {"kind": "stripes", "orientation": "vertical"},
            "system": {"a": 4.0, "leaders": "required"}, "initial": {"seed": 7}}
    sc = parse_scenario(data)
    c = core_section(sc).centralized
    assert c.status == "ok" and "ill-conditioned" in c.modal_status
    pr = sc.problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    cl = analyse_closed_loop(pr, ric, sc.xbar0)
    coeff = _arb_left_null_coefficient(cl.A_closed, pr.psi1, sc.xbar0)
    assert cl.psi1_hat @ sc.xbar0 == pytest.approx(coeff, rel=1e-12)
    assert c.p_predicted == pytest.approx(pattern_amplitude(coeff * pr.psi1[:pr.n], pr.alpha),
                                          rel=1e-12)
    assert c.p_simulated == pytest.approx(c.p_predicted, rel=1e-5)
    assert c.p_simulated_expm == pytest.approx(c.p_predicted, rel=1e-5)
    assert c.cost_simulated == pytest.approx(c.cost_analytic, rel=1e-3)
    assert c.cost_simulated_expm == pytest.approx(c.cost_analytic, rel=1e-3)
