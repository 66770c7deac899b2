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
