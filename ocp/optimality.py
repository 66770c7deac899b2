"""Optimality of P^-'s feedback: finite-horizon transcriptions against the Riccati ODE and J_inf.

For each horizon T_f the finite-horizon problem (4) on [0, T_f] is transcribed
(multiple shooting, collocation) and solved; its optimum is compared with J_T
from the Riccati ODE, and J_T with J_inf = 1/2 xbar0' P^- xbar0. Shooting is
refined on graded meshes until it agrees with J_T to ``SHOOTING_TARGET``;
collocation is refined to measure its order. The checks: J_T increases
towards J_inf at the predicted rate 2 sigma, no admissible input beats J_T,
random admissible perturbations never lower the cost, and the truncated
infinite-horizon feedback costs at least J_T.
"""

import enum
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ocp import clock
from .riccati_ode import finite_horizon_reference, riccati_ode_closed_form
from .simulation import centralized_cost_weight, van_loan_cost
from .settings import DEFAULTS
from .transcription import (Collocation, FiniteHorizonOCP, MultipleShooting, available_solvers,
                            equidistributed_grid)

__all__ = ["HorizonSpec", "RowOutcome", "TranscriptionRow", "Optimality", "HorizonStudy",
           "HorizonPart", "horizon_part", "finite_horizon_study",
           "refine_shooting", "graded_shooting_mesh", "perturbation_check",
           "asymptotic_decay_rate", "unrefined_max_intervals", "SHOOTING_TARGET"]


@dataclass(frozen=True)
class HorizonSpec:
    """The horizons and transcriptions to compare (a scenario's ``[horizons]`` table)."""

    Tf: tuple = (2.0, 5.0, 10.0, 20.0, 40.0)
    intervals_per_unit: float = 20.0
    solvers: tuple = ("hpipm",)
    degree: int = 3
    collocation: str = "radau"
    refine: tuple = (1, 2, 4)
    #: finest collocation mesh of a ladder (solved by the Riccati recursion, linear in the
    #: intervals); longer horizons get coarser ladders
    collocation_max_intervals: int = 800
    #: largest set-up work K^2 N (N + m) of uniform shooting given to a CasADi plugin whose
    #: conic interface takes the stage structure (HPIPM, fatrop): that interface assembles
    #: its stage blocks one at a time into a growing sparse matrix, so its set-up grows as
    #: K^2 while the solve grows as K (docs/limitations.md); above it the row says so
    casadi_setup_limit: float = 4e8
    #: largest K (N + m)^2 (the dense stage blocks of the shooting KKT) of uniform shooting
    #: given to ``kkt-qr``: CasADi's sparse QR of the whole KKT matrix, a cross-check of the
    #: Riccati recursion on the same QP, costs tens of times the recursion's solve (its
    #: symbolic analysis grows with the blocks), so above it the row says it was not run
    kkt_qr_limit: float = 2e6
    #: largest graded shooting mesh the refinement toward the Riccati ODE tries (the section's
    #: memory grows with it: N x N matrices on each interval)
    refine_max_intervals: int = DEFAULTS.refine_max_intervals


class RowOutcome(str, enum.Enum):
    """How one transcription row ended (stored in results.json by its value)."""

    SOLVED = "solved"
    FAILED = "failed"
    #: a limit of [horizons] kept it from its solver; ``status`` names the limit
    NOT_RUN = "not run"


@dataclass(frozen=True)
class TranscriptionRow:
    """One solve: a transcription of the horizon-``Tf`` problem by one solver, against J_T.

    ``outcome`` is a :class:`RowOutcome`; ``status`` is "solved" or, for people, why not.
    """

    Tf: float
    method: str
    intervals: int
    solver: str
    status: str
    cost: float = None
    riccati_ode_cost: float = None
    seconds: float = None
    solver_status: str = None
    relative_gap: float = None
    dynamics_violation: float = None
    stationarity: float = None
    seconds_solve: float = None
    outcome: RowOutcome = None


@dataclass(frozen=True)
class Optimality:
    """The checks that J_inf is the optimum and the transcriptions converge to it."""

    cost_infinite: float = None
    feedback_cost_simulated: float = None
    max_gap_largest_Tf: float = None
    J_T_increasing: bool = None
    J_T_below_J_inf: bool = None
    shooting_not_below_J_T: bool = None
    decay_rate_predicted: float = None
    decay_rate_observed: float = None
    decay_rate_asymptotic: dict = None
    truncated_feedback_at_least_J_T: bool = None
    truncated_feedback: list = None
    perturbation_min_relative_increase: float = None
    shooting_intervals_needed: list = None
    collocation_orders: list = None
    input_convergence: list = None
    riccati_ode: list = None
    status: str = "ok"
    reason: str = None


@dataclass(frozen=True)
class HorizonStudy:
    """Every transcription row, and the optimality checks."""

    rows: tuple
    optimality: Optimality

    @classmethod
    def not_applicable(cls, reason):
        return cls((), Optimality(status="not_applicable", reason=reason))


#: Relative agreement with the Riccati ODE that the shooting refinement aims for.
SHOOTING_TARGET = DEFAULTS.shooting_target
#: Largest shooting mesh the refinement tries, and the solver it uses: the exact KKT solve by
#: the backward Riccati recursion (``riccati``: linear in the intervals, no CasADi set-up).
#: CasADi's sparse QR on the KKT (``kkt-qr``) fills beyond memory on the larger grids, and
#: HPIPM's set-up through CasADi grows about quadratically with the intervals
#: (docs/benchmarks.md).
REFINE_MAX_INTERVALS = DEFAULTS.refine_max_intervals
REFINE_SOLVER = "riccati"
#: Largest K (n+m+m_u)^2 (dense stage blocks of the shooting KKT) the QR refinement is given:
#: the QR's fill grows with it and soon exceeds a workstation's memory; above it the
#: refinement stops and says so.
REFINE_MAX_KKT_BLOCKS = DEFAULTS.refine_max_kkt_blocks
#: Runs of graded steps within this factor are made uniform, so that exact shooting needs one
#: Van Loan exponential per run rather than per step (5 %: the local error h^3 |v'|^2 moves by
#: at most 16 % against the target's factor-2 margin).
GRADED_STEP_TOLERANCE = DEFAULTS.graded_step_tolerance
#: Largest collocation mesh re-solved by the first CasADi plugin as a cross-check of the
#: recursion (above it HPIPM's set-up costs more than the whole section's solves).
CROSS_CHECK_MAX_INTERVALS = DEFAULTS.cross_check_max_intervals


def _row(Tf, res, J_T, seconds, method=None):
    return TranscriptionRow(
        Tf, method or res.method, res.intervals, res.solver, res.status, res.cost, J_T, seconds,
        res.solver_status, (res.cost - J_T) / J_T if res.cost is not None and J_T else None,
        res.dynamics_violation, res.extra.get("stationarity"), res.seconds_solve,
        RowOutcome.SOLVED if res.success else RowOutcome.FAILED)


def _timed_solve(fh, method, solver, progress=None):
    if progress is not None:   # these solves take minutes on the 7 x 7 grids: say what runs
        progress(f"  {type(method).__name__} with {method.intervals} intervals ({solver})")
    t0 = clock.now()
    r = fh.solve(method, solver)
    return r, clock.now() - t0


def graded_shooting_mesh(res, gap, target, max_intervals):
    """A shooting mesh graded to ``res``'s control, sized for relative cost error ``target``.

    Error model: piecewise-constant v loses c * sum_k h_k^3 |v'(t_k)|^2 of cost
    (local best-constant error). The constant c is calibrated on ``res``
    (relative error ``gap``, measured against the Riccati ODE); the new mesh
    equidistributes |v'|^{2/3}, for which sum_k h_k^3 |v'_k|^2 = (int |v'|^{2/3})^3 / K^2.
    """
    tk = res.t_x
    h = np.diff(tk)
    dv = np.linalg.norm(np.diff(res.v, axis=0), axis=1) / (0.5 * (h[1:] + h[:-1]))
    ti = tk[1:-1]
    sum_now = float(np.sum(h[1:-1] ** 3 * dv[1:] ** 2) + h[0] ** 3 * dv[0] ** 2 + h[-1] ** 3 * dv[-1] ** 2)
    rho = np.cbrt(dv ** 2)
    rho = np.maximum(rho, 1e-3 * rho.max())      # keep every part of [0, Tf] resolved
    t = np.concatenate([[tk[0]], ti, [tk[-1]]])
    rho = np.concatenate([[rho[0]], rho, [rho[-1]]])
    I = float(np.sum(0.5 * (rho[1:] + rho[:-1]) * np.diff(t)))
    c = gap / max(sum_now, 1e-300)
    K = int(np.ceil(np.sqrt(c * I ** 3 / target)))
    K = int(min(max(K, res.intervals // 2, 4), max_intervals))
    return MultipleShooting(K, equidistributed_grid(t, rho, K, GRADED_STEP_TOLERANCE))


def asymptotic_decay_rate(pr, P, x0, J_inf, slowest_rate, floor=1e-12):
    """Local decay rate of J_inf - J_T on [T - dT, T] for the largest T whose gap is above
    ``floor * J_inf`` (the Riccati ODE in closed form, no optimisation).

    Between the scenario's horizons faster modes can still dominate the gap (the initial
    state's component on the slowest mode may be small); far out the rate tends to
    2 sigma. J_T is accurate to ~1e-15 J_inf, so gaps down to 1e-12 J_inf carry at least
    two digits. Returns {"T", "rate"} or None.
    """
    if slowest_rate is None or not slowest_rate > 0:
        return None
    dT = 0.5 / slowest_rate
    out, g_prev = None, None
    for k in range(1, 400):
        T = k * dT
        try:
            g = J_inf - 0.5 * float(x0 @ riccati_ode_closed_form(pr, P, T) @ x0)
        except np.linalg.LinAlgError:
            break
        if g <= floor * J_inf:     # below this the gap is dominated by rounding in J_T
            break
        if g_prev is not None:
            out = {"T": T, "rate": float(-np.log(g / g_prev) / dT)}
        g_prev = g
    return out


def refine_shooting(fh, res, J_T, solver=REFINE_SOLVER, max_steps=4, progress=None,
                    max_intervals=REFINE_MAX_INTERVALS):
    """Graded-mesh refinements of the shooting solve ``res`` until it is within
    ``SHOOTING_TARGET`` of the Riccati ODE's ``J_T``, on meshes of at most ``max_intervals``.

    Returns (last result, [(result, seconds) per refinement], note or None). The QR-based
    KKT solve is not given meshes above ``REFINE_MAX_KKT_BLOCKS`` (its fill exhausted 21 GB).
    """
    pr = fh.problem
    steps, note = [], None
    for _ in range(max_steps):
        if not res.success:
            break
        gap = abs(res.cost - J_T) / J_T
        if gap <= SHOOTING_TARGET:
            break
        if res.intervals >= max_intervals:
            note = (f"refinement stopped at {res.intervals} intervals ([horizons] "
                    f"refine_max_intervals = {max_intervals}) before the target "
                    f"{SHOOTING_TARGET:.0e}")
            break
        meth = graded_shooting_mesh(res, gap, SHOOTING_TARGET / 2, max_intervals)
        if solver == "kkt-qr" and meth.intervals * (pr.N + pr.m) ** 2 > REFINE_MAX_KKT_BLOCKS:
            note = (f"refinement to {meth.intervals} intervals not attempted: the KKT "
                    f"({meth.intervals} x {pr.N + pr.m}^2) exceeds REFINE_MAX_KKT_BLOCKS")
            break
        res, secs = _timed_solve(fh, meth, solver, progress)
        steps.append((res, secs))
    return res, steps, note


def perturbation_check(fh, res, rng, n_trials=8):
    """Random admissible perturbations of the optimal input never lower the cost.

    Perturbs v on every interval, propagates the exact ZOH dynamics for the
    state, and evaluates the exact transcribed cost; returns the smallest
    relative cost increase seen (>= 0 up to rounding if the point is optimal).
    """
    qp = fh.transcribe(MultipleShooting(res.intervals, res.extra.get("grid")))
    pr = fh.problem
    N, m, K = pr.N, pr.m, res.intervals
    w0 = np.zeros(qp.nw)
    iu = np.arange(K) * (N + m)
    ix = np.arange(1, K + 1) * (N + m) - N
    for k in range(K):
        w0[iu[k]:iu[k] + m] = res.v[k]
        w0[ix[k]:ix[k] + N] = res.x[k + 1]
    cost0 = 0.5 * w0 @ qp.dot("H", w0) + qp.g @ w0 + qp.c
    # the exact ZOH maps of each interval: x_{k+1} = Phi_k x_k + Gam_k u_k
    Phis, Gams = qp.Phis, qp.Gams
    worst, worst_violation = np.inf, 0.0
    for _ in range(n_trials if K > 1 else 0):
        scale = rng.choice([1e-3, 1e-1, 1.0]) * (np.abs(res.v).max() + 1e-12)
        V = res.v + scale * rng.normal(size=res.v.shape)
        w = w0.copy()
        xk = fh.xbar0.copy()
        for k in range(K):
            w[iu[k]:iu[k] + m] = V[k]
            xk = Phis[k] @ xk + Gams[k] @ V[k]
            w[ix[k]:ix[k] + N] = xk
        # admissible by construction; confirm against the constraint rows themselves,
        # componentwise against the size of their terms (on unstable open loops the perturbed
        # states grow by e^{|Abar| T_f}, and so does the rounding of the propagation)
        worst_violation = max(worst_violation, float(np.max(
            np.abs(qp.dot("A", w) - qp.b)
            / np.maximum(qp.dot("A", np.abs(w), True) + np.abs(qp.b), 1e-300))))
        c = 0.5 * w @ qp.dot("H", w) + qp.g @ w + qp.c
        worst = min(worst, (c - cost0) / abs(cost0))
    if worst_violation > 1e-8:
        return None   # the perturbations were not admissible: no statement
    return float(worst)


def _reference_entry(pr, P, x0, Tf):
    """J_T from the Riccati ODE (closed form and Hamiltonian steps) for one horizon."""
    t0 = clock.now()
    ref = finite_horizon_reference(pr, P, x0, Tf)
    return {"Tf": Tf, "cost": ref.cost, "method": ref.method, "closed_form": ref.closed_form,
            "hamiltonian": ref.hamiltonian, "hamiltonian_steps": ref.steps,
            "hamiltonian_double_steps": ref.hamiltonian_double,
            "relative_spread": ref.spread, "relative_uncertainty": ref.uncertainty,
            "note": ref.note, "seconds": clock.now() - t0}


#: CasADi plugins whose set-up assembles the stage blocks one by one (quadratic in the stages).
STAGE_ASSEMBLY_SOLVERS = ("hpipm", "fatrop")


def _not_run_why(solver, K, pr, spec):
    """Why uniform shooting on K intervals is not given to ``solver`` (None: it is)."""
    if solver in STAGE_ASSEMBLY_SOLVERS:
        work = float(K) ** 2 * pr.N * (pr.N + pr.m)
        if work > spec.casadi_setup_limit:
            return (f"not run: set-up work K^2 N (N + m) = {work:.2g} exceeds [horizons] "
                    f"casadi_setup_limit = {spec.casadi_setup_limit:.2g} (CasADi's {solver} "
                    "interface assembles its stage blocks one at a time, so its set-up grows "
                    "as K^2; raise the limit to run it)")
    if solver == "kkt-qr":
        blocks = float(K) * (pr.N + pr.m) ** 2
        if blocks > spec.kkt_qr_limit:
            return (f"not run: K (N + m)^2 = {blocks:.2g} exceeds [horizons] kkt_qr_limit = "
                    f"{spec.kkt_qr_limit:.2g} (the sparse QR of the whole KKT matrix costs "
                    "tens of times the Riccati recursion it cross-checks; raise the limit to "
                    "run it)")
    return None


def _uniform_shooting(fh, Tf, J_T, K0, solvers, have, rows, progress, spec=HorizonSpec()):
    """Uniform multiple shooting by every solver asked for; returns their results by solver."""
    base_results = {}
    pr = fh.problem
    for s in solvers:
        if s not in have:
            rows.append(TranscriptionRow(Tf, "multiple_shooting", K0, s,
                                         "failed: plugin not available", None, J_T, 0.0,
                                         outcome=RowOutcome.FAILED))
            continue
        why = _not_run_why(s, K0, pr, spec)
        if why:
            rows.append(TranscriptionRow(Tf, "multiple_shooting", K0, s, why, None, J_T, 0.0,
                                         outcome=RowOutcome.NOT_RUN))
            continue
        r, secs = _timed_solve(fh, MultipleShooting(K0), s, progress)
        base_results[s] = r
        rows.append(_row(Tf, r, J_T, secs))
    return base_results


def _graded_shooting(fh, Tf, J_T, K0, base_results, refine, rows, progress, max_intervals):
    """Shooting refined on graded meshes of at most ``max_intervals`` until it agrees with
    the Riccati ODE."""
    r = base_results.get(REFINE_SOLVER) or _timed_solve(fh, MultipleShooting(K0), REFINE_SOLVER)[0]
    r, steps, note = refine_shooting(fh, r, J_T, REFINE_SOLVER, max_steps=4 if refine else 0,
                                     progress=progress, max_intervals=max_intervals)
    for rs, secs in steps:
        rows.append(_row(Tf, rs, J_T, secs, "multiple_shooting_graded"))
    needed = {"Tf": Tf, "intervals": r.intervals, "solver": REFINE_SOLVER,
              "mesh": "uniform" if r.extra.get("grid") is None else "graded",
              "intervals_uniform": K0,
              "relative_gap": (r.cost - J_T) / J_T if r.success else None,
              "meets_target": bool(r.success and abs(r.cost - J_T) / J_T <= SHOOTING_TARGET),
              "note": note}
    return r, needed


def _input_convergence(r, Tf, At, gain, x0):
    """sup |v - v_feedback| over the first half of [0, Tf], where the end effect is small."""
    half = r.t_u <= Tf / 2
    mid = 0.5 * (r.t_x[:-1] + r.t_x[1:])
    step = max(1, half.sum() // 200)
    xs = np.array([sla.expm(At * t) @ x0 for t in mid[half][::step]])
    vfb = -(gain @ xs.T).T
    vms = r.v[half][::step]
    return {"Tf": Tf, "intervals": r.intervals,
            "sup_gap_first_half": float(np.abs(vms - vfb).max()),
            "relative": float(np.abs(vms - vfb).max() / np.abs(vfb).max())}


def _collocation_ladder(fh, Tf, J_T, spec, main, rows, progress):
    """Collocation under mesh refinement (observed order), and one mesh again through the
    scenario's first CasADi plugin as a cross-check of the recursion."""
    base = max(int(np.ceil(spec.intervals_per_unit * Tf / 4)), 2)
    fine = max(spec.refine)
    capped = base * fine > spec.collocation_max_intervals
    if capped:   # keep the ladder's ratios, shrink its meshes to the cap
        base = max(spec.collocation_max_intervals // fine, 2)

    def collocation_row(K, solver):
        rc, secs = _timed_solve(fh, Collocation(K, spec.degree, spec.collocation), solver,
                                progress)
        rows.append(_row(Tf, rc, J_T, secs, f"collocation_{spec.collocation}{spec.degree}"))
        return rc

    errs, first = [], None
    for f in spec.refine:
        rc = collocation_row(base * f, REFINE_SOLVER)
        errs.append((base * f, abs(rc.cost - J_T) / J_T if rc.success else None))
        first = first or rc
    # at most CROSS_CHECK_MAX_INTERVALS: HPIPM's set-up grows ~quadratically with the intervals
    cross = None
    if main != REFINE_SOLVER:
        kx = min(base * spec.refine[0], CROSS_CHECK_MAX_INTERVALS)
        if kx != base * spec.refine[0]:
            first = collocation_row(kx, REFINE_SOLVER)
        rx = collocation_row(kx, main)
        cross = {"solver": main, "intervals": kx, "status": rx.status,
                 "relative_difference": (abs(rx.cost - first.cost) / abs(first.cost)
                                         if rx.success and first.success else None)}
    orders = []
    for (k1, e1), (k2, e2) in zip(errs, errs[1:]):
        if e1 and e2 and e1 > 1e-13 and e2 > 1e-13:
            orders.append(float(np.log(e1 / e2) / np.log(k2 / k1)))
        else:
            orders.append(None)
    return {"Tf": Tf, "intervals": [k for k, _ in errs], "relative_errors": [e for _, e in errs],
            "observed_orders": orders,
            "capped_at": spec.collocation_max_intervals if capped else None,
            "solver": REFINE_SOLVER, "cross_check": cross}


def _observed_decay_rate(ode, J_inf):
    """Decay rate of J_inf - J_T between the last two horizons whose gap carries digits."""
    Ts = np.array([o["Tf"] for o in ode])
    gaps = np.array([J_inf - o["cost"] for o in ode])
    ok = gaps > 1e-11 * J_inf
    if ok.sum() < 2:
        return None
    i1, i2 = np.flatnonzero(ok)[-2:]
    return float(-np.log(gaps[i2] / gaps[i1]) / (Ts[i2] - Ts[i1]))


def _truncated_feedback(At, Mfb, x0, Tf, J_T):
    """The cost of the infinite-horizon feedback truncated at Tf (must be >= J_T)."""
    _, Gfb = van_loan_cost(At, Mfb, Tf)
    return {"Tf": Tf, "feedback_cost_truncated": 0.5 * float(x0 @ Gfb @ x0),
            "riccati_ode_cost": J_T}


#: Seed of the perturbation check's random directions.
PERTURBATION_SEED = 12345


def _perturbation_at(fh, base_results, main, K0):
    """:func:`perturbation_check` at the main plugin's own point, or the recursion's where
    that row was not run, with random directions seeded by :data:`PERTURBATION_SEED`."""
    rng = np.random.default_rng(PERTURBATION_SEED)
    rr = (base_results.get(main) or base_results.get(REFINE_SOLVER)
          or fh.solve(MultipleShooting(K0), REFINE_SOLVER))
    return perturbation_check(fh, rr, rng) if rr.success else None


@dataclass(frozen=True)
class HorizonPart:
    """What :func:`finite_horizon_study` gathers at one horizon T_f (:func:`horizon_part`)."""

    Tf: float
    riccati_ode: dict
    truncated_feedback: dict
    rows: tuple
    shooting_needed: dict
    #: whether shooting at this T_f succeeded (the input check and perturbation need it)
    success: bool
    input_convergence: dict
    collocation_order: dict
    #: the perturbation check, where it was asked for and ran (None otherwise)
    perturbation: float = None


def _main_solver(spec):
    """(solvers, installed, main): the plugins of the rows, those installed, and the main
    transcription's (the first asked for that is installed)."""
    # the exact recursion is always one of the rows: it is the refinement's and the ladders' solver
    solvers = list(spec.solvers) + ([REFINE_SOLVER] if REFINE_SOLVER not in spec.solvers else [])
    have = set(available_solvers())
    return solvers, have, (solvers[0] if solvers and solvers[0] in have else REFINE_SOLVER)


def horizon_part(pr, P, gain, x0, Tf, spec=HorizonSpec(), progress=lambda _msg: None,
                 refine=True, perturb=False):
    """The rows and checks of the finite-horizon problem (4) on [0, T_f]: the Riccati ODE's
    J_T, the truncated feedback, uniform and graded shooting, the input's convergence to the
    feedback's, the collocation ladder, and (``perturb``) the perturbation check. Each
    horizon is independent of the others: :func:`finite_horizon_study` joins them in order.

    Returns
    -------
    HorizonPart
    """
    solvers, have, main = _main_solver(spec)
    At = pr.Abar - pr.Bbar @ gain
    progress(f"horizon T_f = {Tf:g}")
    rows = []
    ode = _reference_entry(pr, P, x0, Tf)
    J_T = ode["cost"]
    trunc = _truncated_feedback(At, centralized_cost_weight(pr, P), x0, Tf, J_T)
    fh = FiniteHorizonOCP(pr, x0, Tf)
    K0 = _uniform_intervals(spec, Tf)
    base_results = _uniform_shooting(fh, Tf, J_T, K0, solvers, have, rows, progress, spec)
    r, needed = _graded_shooting(fh, Tf, J_T, K0, base_results, refine, rows, progress,
                                 spec.refine_max_intervals)
    v_gap = _input_convergence(r, Tf, At, gain, x0) if r.success else None
    perturbation = (_perturbation_at(fh, base_results, main, K0)
                    if perturb and r.success else None)
    order = _collocation_ladder(fh, Tf, J_T, spec, main, rows, progress)
    return HorizonPart(Tf, ode, trunc, tuple(rows), needed, bool(r.success), v_gap, order,
                       perturbation)



def _uniform_intervals(spec, Tf):
    return max(int(np.ceil(spec.intervals_per_unit * Tf)), 4)


def unrefined_max_intervals(spec):
    """The largest mesh the section solves before any graded refinement (``spec``, a
    :class:`HorizonSpec`): uniform shooting at the longest horizon, or the finest collocation
    mesh."""
    return max(max(_uniform_intervals(spec, Tf) for Tf in spec.Tf),
               spec.collocation_max_intervals)


def _perturbation_of(pr, x0, Tf, spec):
    """The perturbation check at T_f alone (where the first horizon's shooting failed)."""
    _, have, main = _main_solver(spec)
    fh, K0 = FiniteHorizonOCP(pr, x0, Tf), _uniform_intervals(spec, Tf)
    base = {main: fh.solve(MultipleShooting(K0), main)} if main in have else {}
    return _perturbation_at(fh, base, main, K0)


def finite_horizon_study(pr, P, gain, slowest_rate, x0, spec=HorizonSpec(),
                         feedback_cost=None, progress=lambda _msg: None, refine=True,
                         parts=None):
    """Rows for every horizon and method, the Riccati ODE, J_inf and the optimality checks.

    Parameters
    ----------
    pr : PatternProblem
    P, gain : ndarray
        P^- and its feedback gain R^-1 Bbar' P^-.
    slowest_rate : float or None
        Slowest decay rate of the closed loop (None: not available).
    x0 : ndarray
        xbar(0).
    spec : HorizonSpec
    feedback_cost : float, optional
        The simulated cost of the feedback over [0, inf), reported beside J_inf.
    refine : bool
        Refine shooting on graded meshes towards ``SHOOTING_TARGET``.
    parts : sequence of HorizonPart, optional
        :func:`horizon_part` at every T_f of ``spec``, in order, computed elsewhere (the
        first with ``perturb=True``); computed here where not given.

    Returns
    -------
    HorizonStudy
    """
    if parts is None:
        parts = [horizon_part(pr, P, gain, x0, Tf, spec, progress, refine, perturb=(i == 0))
                 for i, Tf in enumerate(spec.Tf)]
    J_inf = 0.5 * float(x0 @ P @ x0)
    ode = [q.riccati_ode for q in parts]
    rows = tuple(row for q in parts for row in q.rows)
    # the check runs at the first horizon whose shooting succeeded and whose main row ran
    perturb = None
    for i, q in enumerate(parts):
        if q.success and perturb is None:
            perturb = q.perturbation if i == 0 else _perturbation_of(pr, x0, q.Tf, spec)
    observed = _observed_decay_rate(ode, J_inf)
    asymptotic = asymptotic_decay_rate(pr, P, x0, J_inf, slowest_rate)
    costs = [o["cost"] for o in ode]
    opt = Optimality(
        cost_infinite=J_inf,
        feedback_cost_simulated=feedback_cost,
        max_gap_largest_Tf=float(abs(J_inf - ode[-1]["cost"]) / J_inf),
        J_T_increasing=bool(all(b >= a - 1e-12 * J_inf for a, b in zip(costs, costs[1:]))),
        J_T_below_J_inf=bool(all(c <= J_inf * (1 + 1e-12) for c in costs)),
        # an admissible input cannot beat J_T: a shooting optimum below it by more than the
        # reference's uncertainty would be a wrong reference or a wrong solve
        shooting_not_below_J_T=bool(all(
            r.cost >= r.riccati_ode_cost * (1 - max(np.nan_to_num(o["relative_uncertainty"]), 1e-12))
            for r in rows if r.cost is not None and r.method.startswith("multiple_shooting")
            for o in ode if o["Tf"] == r.Tf)),
        decay_rate_predicted=2 * slowest_rate if slowest_rate is not None else None,
        decay_rate_observed=observed,
        decay_rate_asymptotic=asymptotic,
        truncated_feedback_at_least_J_T=bool(all(
            t["feedback_cost_truncated"] >= t["riccati_ode_cost"] * (1 - 1e-10)
            for t in (q.truncated_feedback for q in parts))),
        truncated_feedback=[q.truncated_feedback for q in parts],
        perturbation_min_relative_increase=perturb,
        shooting_intervals_needed=[q.shooting_needed for q in parts],
        collocation_orders=[q.collocation_order for q in parts],
        input_convergence=[q.input_convergence for q in parts if q.success],
        riccati_ode=ode)
    return HorizonStudy(rows, opt)
