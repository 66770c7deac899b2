"""The typed pipeline: records, the serializer, the error hierarchy, the barrier's steps."""

import json

import numpy as np
import pytest

from lmi.interior.codesign_barrier import BarrierError, BarrierProblem
from lmi.interior.newton import centre, newton_step
from lmi.ladder import RUNG_KEYS, ChiLadder, LadderSettings, chi_ladder
from ocp import (InputError, NotObservableError, NumericalFailure, PatternbenchError,
                 minimal_psd_riccati)
from ocp.observer import (ObserverDesignError, amplitude_range, choose_chi, design_observer,
                          distributed_limit, stability_threshold)
from scenarios import ScenarioError, parse_scenario
from scenarios.records import run_from_dict, run_to_dict
from scenarios.report import agrees_with_printed
from scenarios.results import to_jsonable
from scenarios.runner import run_scenario

from .problems import path_problem


def _scenario(**tables):
    data = {"name": "t", "graph": {"kind": "path", "n": 5}, "pattern": {"alpha": [1, 1, 1, 1, -1]},
            "system": {"a": 0.0, "leaders": [3, 4, 5]}, "initial": {"seed": 5},
            "observer": {"chi": 1.0, "seed": 55}}
    data.update(tables)
    return parse_scenario(data, "t.toml")


def test_error_hierarchy_has_two_branches():
    assert issubclass(InputError, PatternbenchError) and issubclass(InputError, ValueError)
    assert issubclass(NumericalFailure, PatternbenchError) and issubclass(NumericalFailure, RuntimeError)
    assert issubclass(ScenarioError, InputError) and issubclass(NotObservableError, InputError)
    assert issubclass(ObserverDesignError, NumericalFailure)
    assert issubclass(BarrierError, NumericalFailure)
    assert not issubclass(NumericalFailure, ValueError)
    # a scheduler that does not answer is not a bad scenario file, and bad options are input
    from ocp.errors import ConnectionFailure
    from scenarios.cluster import ClusterConnectionError, ClusterError
    assert issubclass(ClusterConnectionError, ConnectionFailure)
    assert not issubclass(ClusterConnectionError, (InputError, ScenarioError))
    assert issubclass(ClusterError, InputError) and not issubclass(ClusterError, ScenarioError)


def test_a_library_value_error_is_recorded_but_an_input_error_is_not():
    """The blocks that record numpy's and scipy's ValueError as a failed solve re-raise the
    package's own InputError (also a ValueError)."""
    from ocp.errors import reraise_input_error
    from ocp.observer.slow_fast import SlowFastSystem
    with pytest.raises(InputError):
        try:
            SlowFastSystem(path_problem(3, 1), None)
        except ValueError as exc:
            reraise_input_error(exc)
    assert reraise_input_error(ValueError("array must not contain infs or NaNs")) is None


def test_the_ladder_is_the_same_with_an_executor():
    """Its tasks handed to a thread pool (a concurrent.futures executor) or run in order here,
    the ladder's record is the same: where a task runs does not change what it returns."""
    from concurrent.futures import ThreadPoolExecutor
    pr = path_problem(5, 3)
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    th = stability_threshold(pr, d)
    here = chi_ladder(pr, d, th, LadderSettings())
    with ThreadPoolExecutor(2) as pool:
        there = chi_ladder(pr, d, th, LadderSettings(), executor=pool)

    def claims(lad):
        out = lad.to_dict()
        out.pop("seconds")
        for v in list(out["certificate"].values()) + list(out["codesign_bound"].values()):
            v.pop("seconds")
        return json.loads(json.dumps(to_jsonable(out)))
    assert claims(here) == claims(there)
    assert sum(r.certified is True for r in here.rungs) >= 5


def test_results_round_trip_through_json():
    """run_to_dict -> JSON -> run_from_dict -> run_to_dict is the identity on what is stored."""
    sc = _scenario(horizons={"Tf": [1.0, 2.0], "intervals_per_unit": 10, "solvers": ["riccati"]})
    run = run_scenario(sc, sections=("core", "observer", "chi", "finite_horizon"), refine=False)
    d = json.loads(json.dumps(to_jsonable(run_to_dict(run))))
    again = json.loads(json.dumps(to_jsonable(run_to_dict(run_from_dict(d)))))
    assert again == d
    assert d["schema_version"] >= 2 and set(d["seconds"]) == {"core", "observer", "chi",
                                                                "finite_horizon"}
    # every rung is present in every column, in ladder order
    for col in ("effective_gain", "certified", "seconds", "reason", "ratio_to_exact_threshold"):
        assert list(d["chi"][col]) == list(RUNG_KEYS)


def test_reference_values_drive_the_claims_rows_not_the_name():
    from scenarios.report import claims_table
    plain = _scenario()
    ref = _scenario(reference={"lambda2": 1.0, "p_centralized": 1.0})
    run = run_scenario(plain, sections=("core",))
    assert not any(r[0].startswith("Section 5") for r in claims_table(plain, run))
    rows = {r[0]: r for r in claims_table(ref, run)}
    # lambda_2 of the 3-leader path is exactly 1 (closed form 2 - 2 cos(pi / 3))
    assert rows["Section 5: lambda_2(L_1)"][3] == "holds"
    p = run.core.centralized.p_predicted
    assert rows["Section 5: centralized limit ~ 1"][3] == ("holds" if abs(abs(p) - 1) <= 0.5 else
                                                           "differs")
    with pytest.raises(ScenarioError, match=r"\[reference\] chi"):
        _scenario(reference={"chi": "large"})
    with pytest.raises(ScenarioError, match=r"\[reference\] beta"):
        _scenario(reference={"beta": 1.0})


def test_agrees_with_printed_uses_the_printed_digits():
    assert agrees_with_printed(0.19806, 0.198) and not agrees_with_printed(0.1986, 0.198)
    assert agrees_with_printed(3.34, 3.3) and not agrees_with_printed(3.36, 3.3)
    assert not agrees_with_printed(3297701.5, 3211.0)


def test_choose_chi():
    from ocp.observer import ThresholdResult, ThresholdStatus
    thr = ThresholdResult(ThresholdStatus.OK, 2.0)
    assert choose_chi("paper", 5.0, thr, False)[0] == 5.0
    assert choose_chi("threshold", 5.0, thr, False)[0] == 4.0
    assert choose_chi(7.0, 5.0, thr, False)[0] == 7.0
    assert choose_chi("threshold", None, thr, True)[0] == 0.0
    chi, why = choose_chi("threshold", 5.0,
                          ThresholdResult(ThresholdStatus.FAILED, reason="lost"), False)
    assert chi is None and why == "lost"


def test_amplitude_range_is_attained_at_box_corners():
    """The limit is affine in xhat0, so its range over a box is attained at corners: brute force."""
    pr = path_problem(4, 2)
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    des = design_observer(pr, ric.P)
    from ocp.closed_loop import analyse_closed_loop
    x0 = np.random.default_rng(1).uniform(-5, 5, pr.N)
    cl = analyse_closed_loop(pr, ric, x0)
    chi = 2 * stability_threshold(pr, des).threshold + 1.0
    lim = distributed_limit(pr, des, cl.psi1_hat, chi, x0, np.zeros((pr.m, pr.N)))
    lo, hi = amplitude_range(lim, -1.0, 2.0)
    rng = np.random.default_rng(2)
    vals = []
    for _ in range(200):
        xh = rng.choice([-1.0, 2.0], size=(pr.m, pr.N))
        vals.append(distributed_limit(pr, des, cl.psi1_hat, chi, x0, xh)["coefficient"])
    assert lo - 1e-9 * abs(lo) <= min(vals) and max(vals) <= hi + 1e-9 * abs(hi)
    # the extreme corner itself
    g = lim["gradient"].reshape(pr.m, pr.N)
    xh = np.where(g > 0, 2.0, -1.0)
    assert distributed_limit(pr, des, cl.psi1_hat, chi, x0, xh)["coefficient"] == pytest.approx(hi, rel=1e-10)


@pytest.fixture(scope="module")
def barrier_problem():
    pr = path_problem(5, 3)
    des = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    bp = BarrierProblem(pr, des, per_leader=False, use_y=True, margin=1e-7)
    chi, Ts, Y = bp.feasible_start()
    bp.tau = bp.tau_z = 1e4 * float(np.trace(Ts[0]))
    return bp, chi, Ts, Y


def test_barrier_start_is_strictly_feasible(barrier_problem):
    bp, chi, Ts, Y = barrier_problem
    assert np.linalg.eigvalsh(bp.build_M(chi, Ts, Y)).max() < -bp.margin
    assert np.linalg.eigvalsh(Ts[0]).min() > 1.0
    assert np.isfinite(bp.phi((chi, Ts, Y), 1.0))
    assert bp.phi((-chi, Ts, Y), 1.0) == np.inf          # chi <= 0 is outside the domain


def test_barrier_gradient_and_hessian_against_finite_differences(barrier_problem):
    """The analytic Newton system against central differences of the barrier objective."""
    bp, chi, Ts, Y = barrier_problem
    t = 3.0
    rng = np.random.default_rng(7)
    Y = 0.01 * np.eye(bp.N)      # a point with the consensus term active
    g, H = bp.newton_system((chi, Ts, Y), t)
    d = rng.normal(size=bp.nv)

    def at(x):
        c = chi + x[0]
        T = [Ts[0] + bp.unsvec(x[1:1 + bp.p])]
        return bp.phi((c, T, Y + bp.unsvec(x[bp.sy])), t)

    def grad(x):
        c = chi + x[0]
        T = [Ts[0] + bp.unsvec(x[1:1 + bp.p])]
        return bp.newton_system((c, T, Y + bp.unsvec(x[bp.sy])), t)[0]

    # T - I starts with eigenvalue 1e-3: steps well inside the barrier's curvature radius
    d *= 1e-7 / np.linalg.norm(d)
    fd = (at(d) - at(-d)) / 2
    assert fd == pytest.approx(g @ d, rel=1e-6)
    hd = (grad(d) - grad(-d)) / 2
    assert np.allclose(hd, H @ d, rtol=1e-5, atol=1e-8 * np.abs(H @ d).max())


def test_barrier_centring_decreases_the_objective(barrier_problem):
    bp, chi, Ts, Y = barrier_problem
    t, _ = bp.initial_t((chi, Ts, Y))
    f0 = bp.phi((chi, Ts, Y), t)
    c = centre(bp, (chi, Ts, Y), t, 50)
    assert bp.phi(c.x, t) < f0 and c.steps >= 1
    assert c.decrement < 1e-6 or c.stalled


def test_ladder_for_a_single_leader_is_not_applicable():
    pr = path_problem(4, 1)
    lad = chi_ladder(pr, None, {}, LadderSettings())
    assert lad.status == "not_applicable" and "single leader" in lad.reason
    d = lad.to_dict()
    assert d["status"] == "not_applicable" and all(d[k] is None for k in RUNG_KEYS)
    assert ChiLadder.from_dict(d).to_dict() == d


def test_casadi_setup_limits_mark_rows_not_run_and_the_rest_agree():
    """A uniform mesh over a set-up limit is not given to HPIPM or to the KKT's sparse QR;
    the recursion still solves it, and on the meshes under the limits all three agree (three
    methods, one QP)."""
    sc = _scenario(horizons={"Tf": [1.0, 4.0], "intervals_per_unit": 10,
                             "solvers": ["hpipm", "kkt-qr"],
                             "casadi_setup_limit": 20.0 ** 2 * 8 * 11,   # N = 8, m = 3
                             "kkt_qr_limit": 20.0 * 11 ** 2})
    run = run_scenario(sc, sections=("core", "finite_horizon"))
    rows = [r for r in run.finite_horizon.rows if r.method == "multiple_shooting"]
    by = {(r.Tf, r.solver): r for r in rows}
    for s, limit in (("hpipm", "not run: set-up work"), ("kkt-qr", "not run: K (N + m)^2")):
        assert by[(1.0, s)].status == "solved"                       # 10 intervals: under
        assert by[(4.0, s)].status.startswith(limit)                 # 40 intervals: over
        assert by[(4.0, s)].cost is None
        assert by[(1.0, s)].cost == pytest.approx(by[(1.0, "riccati")].cost, rel=1e-9)
    assert by[(4.0, "riccati")].status == "solved"


def test_newton_step_on_a_numerically_singular_hessian():
    """Where H (PSD) is singular to working precision the step still solves H dx = -g for a
    gradient in H's range, and it is a descent direction (-g^T dx > 0)."""
    rng = np.random.default_rng(11)
    V, _ = np.linalg.qr(rng.normal(size=(40, 40)))
    w = np.r_[np.logspace(0, 8, 30), np.zeros(10)]
    H = (V * w) @ V.T
    H = (H + H.T) / 2
    g = H @ rng.normal(size=40)
    dx = newton_step(H, g)
    assert np.linalg.norm(H @ dx + g) <= 1e-8 * np.linalg.norm(g)
    assert -g @ dx > 0
    # a definite H: the exact Newton step
    Hd = (V * np.logspace(0, 3, 40)) @ V.T
    np.testing.assert_allclose(newton_step(Hd, g), -np.linalg.solve(Hd, g), rtol=1e-10)


def test_two_centrings_without_a_descent_direction_end_the_path():
    """A barrier whose Newton direction ascends at every point (an indefinite Hessian, as
    rounding leaves on the 7 x 7 grids' restricted co-design): the first centring stalls,
    the second at t mu stalls at its first step, and the path ends there, "stalled", with
    its feasible start, instead of raising t until the gap test."""
    from lmi.interior.newton import follow_central_path

    class Indefinite:
        systems = 0

        def phi(self, x, t):
            return t * x[0] - np.log(x[0])

        def newton_system(self, x, t):
            self.systems += 1
            return np.array([t - 1.0 / x[0]]), np.array([[-1.0]])

        def direction(self, dx):
            return dx

        def moved(self, x, d, step):
            return x + step * d

        def objective(self, x):
            return float(x[0])

    pb = Indefinite()
    x, status, info = follow_central_path(pb, np.array([1.0]), 10.0, 1.0, mu=10.0, tol=1e-12)
    assert status == "stalled" and x[0] == 1.0
    assert info["outer_iterations"] == 2 and info["newton_steps"] == 2 == pb.systems
    assert info["stalled_centrings"] == 2


def test_a_graded_mesh_cap_stops_the_refinement_and_says_so():
    """With [horizons] refine_max_intervals below what the target needs, the graded mesh
    stops at the cap, its gap to the Riccati ODE stays above the target, and the record says
    why; without the cap the same horizon reaches the target."""
    from ocp.optimality import SHOOTING_TARGET
    base = {"Tf": [4.0], "intervals_per_unit": 10, "solvers": ["riccati"]}
    free = run_scenario(_scenario(horizons=base), sections=("core", "finite_horizon"))
    need = free.finite_horizon.optimality.shooting_intervals_needed[0]
    assert need["meets_target"] and need["intervals"] > 60
    capped = run_scenario(_scenario(horizons={**base, "refine_max_intervals": 60}),
                          sections=("core", "finite_horizon"))
    got = capped.finite_horizon.optimality.shooting_intervals_needed[0]
    assert got["intervals"] <= 60 and not got["meets_target"]
    assert abs(got["relative_gap"]) > SHOOTING_TARGET
    assert "refine_max_intervals = 60" in got["note"]
