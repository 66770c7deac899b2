"""The co-design rungs of the chi ladder: T (common) or T_j (per leader) chosen with chi.

``codesign_common`` / ``codesign_per_leader``: T (or T_j per leader, used as chi T_j^{-1} in
eq. 10) as decision variables with chi,

    blkdiag(Lambda_j(T_j)) + T_bar K + K^T T_bar - 2 chi (L_1 (x) I) < 0,   T_j >= I,

minimising chi, which then bounds the effective gain chi lambda_max(T_j^{-1}). Solved by the
barrier method of :mod:`lmi.interior.codesign_barrier` (by default) or by Clarabel through cvxpy;
every point is certified by :func:`lmi.proofs.certificate.certify_codesign`.
"""


import numpy as np

from ocp import clock
from ocp.clock import Deadline
from ocp.linalg import symmetric_part as _sym
from ocp.observer import effective_gain, error_matrix, leader_error_dynamics

from ..proofs.certificate import certify_codesign
from ..proofs.dual_bound import OPTIMUM_GAP, BoundStatus, DualBound, codesign_dual_bound, relative_gap
from ..closed_form import codesign_base, consensus_reduction
from ..interior.codesign_barrier import (BarrierError, BarrierTooLarge, NoFeasibleStart, codesign_barrier,
                               codesign_scale, codesign_scaled_barrier, per_leader_misfit)
from ..interior.newton import TIME_BUDGET, WORK_BUDGET, PathBudget
from ..rung import RungResult, RungStatus
from ..interior.solvers import (CODESIGN_SOLVERS, CODESIGN_TOL, MARGIN, OPTIMAL, codesign_method,
                      resolve_solver, solve_cvxpy)

__all__ = ["codesign", "better_of"]

#: The solver status of a co-design whose barrier found no strictly feasible start.
NO_START = "no strictly feasible start"

#: How an interior point's path ended (:func:`lmi.interior.newton.follow_central_path`), as the
#: rung's (status, limit).
PATH_ENDS = {"converged": (RungStatus.OPTIMUM, None), "stalled": (RungStatus.STALLED, None),
             "max_newton": (RungStatus.FEASIBLE, "Newton-step cap"),
             WORK_BUDGET: (RungStatus.BUDGET, "work budget"),
             TIME_BUDGET: (RungStatus.BUDGET, "time limit")}


def codesign(problem, design, per_leader=True, solver="auto", consensus_term=None, gflop=None,
             max_seconds=None):
    """Co-design T_j (per leader, or one common T) and chi: minimise chi s.t. T_j >= I and

    blkdiag((Abar - F_j C_j)^T T_j + T_j (Abar - F_j C_j)) + T_bar K + K^T T_bar
    - 2 chi (L_1 (x) I) < 0,

    posed in the original coordinates, where the matrix is sparse in the
    decision variables (a congruence with the dense consensus basis [U_c, U_r]
    is equivalent but makes every entry depend on every T_j, which slows every Clarabel
    iteration). With T_j >= I the effective gain chi lambda_max(T_j^{-1}) is at most chi.
    ``solver`` is one of :data:`lmi.interior.solvers.CODESIGN_SOLVERS`: "auto", "primal_dual" and
    "barrier" solve with the structure-exploiting interior points of
    :mod:`lmi.interior.codesign_barrier` (same scaling and margin; "auto" picks by
    :func:`lmi.interior.solvers.codesign_method`), "clarabel" with Clarabel at gap and feasibility tolerances
    ``CODESIGN_TOL``; the returned chi is inflated and certified independently either way
    (:func:`lmi.proofs.certificate.certify`). ``gflop`` bounds the estimated work of the interior
    points' Newton systems (:func:`lmi.interior.codesign_barrier.newton_flops`), shared by every solve
    of this call (None: no bound beyond their iteration caps); ``max_seconds`` is the user's
    opt-in wall-clock limit (None: none). A point either stopped is feasible, not an
    optimum, and its reason says which stopped it.

    With a common T the Lyapunov matrix gets a consensus term,
    P = I (x) T + 1 1^T (x) Y (Y symmetric, T + m Y > 0): the LMI above gains
    (1 1^T (x) Y) W0 + W0^T (1 1^T (x) Y), W0 = blkdiag(Abar - F_j C_j) + K, and stays
    linear because (1 1^T (x) Y) T_bar^{-1} (L_1 (x) I) = 0. Without it V is block
    diagonal and the certified chi lies much further above the design's own threshold
    (docs/lmi.md). Per leader the same term would make the LMI bilinear.
    ``consensus_term`` (default: on for a common T): when the point with the term is
    not certified, the co-design is repeated without it and the certified one of the
    two is returned; the reason says so. (The term's optimum can lie where the LMI's
    margin is at the rounding level of its norm.)
    """
    solver = resolve_solver(solver, CODESIGN_SOLVERS)
    if consensus_term is None:
        consensus_term = not per_leader
    # one budget for every solve of this call
    budget = PathBudget(None if gflop is None else 1e9 * gflop, Deadline(max_seconds))
    if not consensus_term or per_leader:
        return _codesign(problem, design, per_leader, solver, False, budget)
    r = _codesign(problem, design, False, solver, True, budget)
    # the start has Y = 0, so without a start with the term there is none without it either
    if r.certified or r.checks.get("feasible_start") is False:
        return r
    r0 = _codesign(problem, design, False, solver, False, budget)
    clocked = r.wall_clock or r0.wall_clock
    seconds = r.seconds + r0.seconds
    if r0.certified:
        return r0.but(reason=f"{r0.reason}; with the consensus term: not certified ({r.reason})",
                      seconds=seconds, wall_clock=clocked)
    return r.but(reason=f"{r.reason}; without the consensus term: not certified ({r0.reason})",
                 seconds=seconds, wall_clock=clocked)


def _codesign(problem, design, per_leader, solver, use_y, budget):
    """One co-design solve within ``budget`` (a :class:`lmi.interior.newton.PathBudget`); see
    :func:`codesign`."""
    if solver == "clarabel":
        return _codesign_by_cvxpy(problem, design, per_leader, solver, use_y)
    methods = codesign_method(solver, per_leader)
    r = None
    for method in methods:
        first = r
        r = _codesign_by_interior_point(problem, design, per_leader, use_y, budget, method)
        if first is not None:
            r = better_of(first, r)
        # a second method only where the first ran to a point that is not an optimum
        if r.status in (RungStatus.OPTIMUM, RungStatus.RESTRICTED) or r.solver != method:
            break
    return optimum_by_gap(r)


def optimum_by_gap(r):
    """``r`` with status OPTIMUM kept only where its dual bound is proven and the relative gap
    of its certified chi to it is at most :data:`lmi.proofs.dual_bound.OPTIMUM_GAP`; else
    FEASIBLE, its limit the gap (or the want of a proven bound)."""
    if r.status is not RungStatus.OPTIMUM:
        return r
    gap = relative_gap(r.chi if r.certified else None, r.dual_bound)
    if gap is not None and gap <= OPTIMUM_GAP:
        return r
    if gap is not None:
        limit = f"relative gap {gap:.1e} to the proven dual bound"
    else:
        why = r.dual_bound.status.value if r.dual_bound is not None else "no dual point"
        limit = f"no proven dual bound ({why})"
    return r.but(status=RungStatus.FEASIBLE, limit=limit,
                 reason=f"{r.reason}; not called an optimum: {limit}")


def better_of(first, second, by="chi"):
    """The certified one of two co-design points found one after the other, the lower in
    ``by`` ("chi", or "effective_gain" where their T_j differ in scale), with both methods'
    seconds and what the other one found in its reason."""
    total = first.seconds + second.seconds
    a, b = getattr(first, by), getattr(second, by)
    keep_first = first.certified and (not second.certified or a < b)
    best, other = (first, second) if keep_first else (second, first)
    order = "after it" if keep_first else "first"
    value = getattr(other, by)
    what = by.replace("_", " ")
    found = f"no {what}" if value is None else f"{what} {value:.6g}"
    return best.but(dual_bound=higher_bound(first.dual_bound, second.dual_bound),
                    reason=(f"{best.reason}; the {(other.solver or 'other').replace('_', '-')} "
                            f"method {order}: {other.reason} "
                            f"({found}{', certified' if other.certified else ''})"),
                    seconds=total, wall_clock=first.wall_clock or second.wall_clock)


def higher_bound(a, b):
    """The higher of two dual bounds on one problem (a proven one over any other)."""
    proven = [x for x in (a, b) if x is not None and x.status is BoundStatus.PROVEN]
    if proven:
        return max(proven, key=lambda x: x.value)
    return a if a is not None else b


#: Dual points tried: the last iterate and the ones where the gap fell below each of the
#: powers of ten before it. The last one is not always the best: complementarity drives
#: the D_j towards singular while the dual residual's rounding grows, and the bound pays
#: that residual times the trace bound.
DUAL_POINTS_TRIED = 5


def _dual_bound(problem, design, Zs, per_leader, use_y, trace_bound=None, trace_bound_y=None):
    """The highest proven dual bound of a solve's last :data:`DUAL_POINTS_TRIED` dual points
    (latest last), or why the latest gives none."""
    if not Zs:
        return DualBound.none("the solve returned no dual point")
    tried = [codesign_dual_bound(problem, design, Z, per_leader, use_y, trace_bound=trace_bound,
                                 trace_bound_y=trace_bound_y)
             for Z in Zs[-DUAL_POINTS_TRIED:]]
    b = tried[-1]
    for k, t in enumerate(reversed(tried)):
        if higher_bound(b, t) is t and t is not b:
            b = t.but(detail=f"{t.detail}; from the dual iterate {k} decade(s) of gap before "
                             "the last")
    what = ("one T_j per leader" if per_leader else
            "a common T with the consensus term" if use_y else "a common T")
    return b.but(detail=f"{b.detail} (the co-design with {what})")


def _key(per_leader):
    return "codesign_per_leader" if per_leader else "codesign_common"


def _codesign_by_interior_point(problem, design, per_leader, use_y, budget, method):
    t0 = clock.now()
    key = _key(per_leader)
    try:
        # with the consensus term a tighter trace bound (its slack is reported): with the
        # looser one the barrier can stall where the LMI's margin reaches the rounding level
        # of its norm
        chi_b, T_list, st, info = codesign_barrier(
            problem, design, per_leader, consensus_term=use_y, margin=MARGIN,
            trace_factor=1e2 if use_y else 1e4, budget=budget, method=method)
    except BarrierError as exc:
        if per_leader and isinstance(exc, BarrierTooLarge):
            return _codesign_scaled(
                problem, design, per_leader_misfit(exc.variables, exc.workspace_bytes),
                budget, t0)
        no_start = isinstance(exc, NoFeasibleStart)
        return RungResult(key, None, None, False, clock.now() - t0, str(exc),
                          status=RungStatus.FAILED if no_start else RungStatus.NOT_RUN,
                          checks={"feasible_start": False} if no_start else {},
                          solver_status=NO_START if no_start else "not run")
    Y = info.pop("Y", None)
    bound = (DualBound.none("its path was not begun, so it has no dual iterate")
             if info.get("not_begun") else
             _dual_bound(problem, design, info.pop("Z", None), per_leader, use_y,
                         info.get("trace_bound"), info.get("trace_bound_y")))
    status, limit = PATH_ENDS[st]
    r = certify_codesign(problem, design, key, chi_b, T_list, f"{method} {st}", t0, info, Y=Y,
                         status=status, limit=limit, solver=method,
                         wall_clock=st == TIME_BUDGET, dual_bound=bound)
    name = method.replace("_", "-")
    more = ""
    if st in ("max_newton", WORK_BUDGET, TIME_BUDGET):   # a strictly feasible iterate
        cap = ("its iteration cap" if st == "max_newton" else
               f"its work budget ({_gflop(budget)} of [lmi] codesign_gflop)"
               if st == WORK_BUDGET else
               f"the user's time limit ([lmi] codesign_seconds = {budget.deadline.seconds:g})")
        more = (f"; the {name} method stopped at {cap} after {info['newton_steps']} "
                "Newton steps" + (f" ({info['not_begun']})" if info.get("not_begun") else "")
                + ": chi is a feasible point, not the co-design optimum")
    if st == "stalled":   # a certified feasible point, not a proven optimum
        why = (f"Newton decrement {info['final_newton_decrement']:.1e} at the last centring"
               if method == "barrier" else
               f"dual residual {info['dual_residual']:.1e} where the gap was reached, or no "
               "step left")
        more = (f"; the {name} method stalled ({why}): chi is an upper bound on the "
                "co-design optimum")
    return r.but(reason=r.reason + more)


def _codesign_by_cvxpy(problem, design, per_leader, solver, use_y):
    import cvxpy as cp
    t0 = clock.now()
    key = _key(per_leader)
    N, m = problem.N, problem.m
    Acl = leader_error_dynamics(problem, design)
    Kc = design.K_coupling
    s = codesign_scale(problem, design)
    if per_leader:
        Ts = [cp.Variable((N, N), symmetric=True) for _ in range(m)]
    else:
        Tc = cp.Variable((N, N), symmetric=True)
        Ts = [Tc] * m
    chi = cp.Variable()
    Tbar = cp.bmat([[Ts[j] if j == k else np.zeros((N, N)) for k in range(m)] for j in range(m)])
    Lam = cp.bmat([[(Acl[j].T @ Ts[j] + Ts[j] @ Acl[j]) / s if j == k else np.zeros((N, N))
                    for k in range(m)] for j in range(m)])
    TK = Tbar @ (Kc / s)
    expr = Lam + TK + TK.T - (2 / s) * chi * np.kron(design.L1, np.eye(N))
    cons = [chi >= 0]
    Yv = None
    if use_y:   # the consensus term of the Lyapunov matrix, as in lmi.interior.codesign_barrier
        Yv = cp.Variable((N, N), symmetric=True)
        Dk = error_matrix(problem, design, 0.0) / s      # W0 = blkdiag(Abar - F_j C_j) + K
        YD = cp.kron(np.ones((m, m)), Yv) @ Dk
        expr = expr + YD + YD.T
        cons.append(Tc + m * Yv >> 0)
    lmi_con = (expr + expr.T) / 2 << -MARGIN * np.eye(m * N)
    cons.append(lmi_con)
    cons += [T >> np.eye(N) for T in (Ts if per_leader else [Tc])]
    prob = cp.Problem(cp.Minimize(chi), cons)
    st = solve_cvxpy(prob, solver, tol=CODESIGN_TOL)
    if st != OPTIMAL or chi.value is None:
        return RungResult(key, None, None, False, clock.now() - t0, f"solver status {st}",
                          solver=solver, status=RungStatus.FAILED, solver_status=str(st))
    Zc = lmi_con.dual_value
    bound = _dual_bound(problem, design, [] if Zc is None else [Zc], per_leader, use_y)
    return certify_codesign(problem, design, key, float(chi.value), [_sym(T.value) for T in Ts],
                            str(st), t0, Y=None if Yv is None else _sym(Yv.value),
                            status=RungStatus.OPTIMUM, solver=solver, dual_bound=bound)


def _least_chi_for(problem, design, T_list):
    """The least chi at which T_list satisfies the co-design LMI: the generalised eigenvalue of
    the consensus reduction."""
    red = consensus_reduction(codesign_base(problem, design, T_list), design.L1, problem.N)
    return float(np.linalg.eigvalsh(red.S_scaled).max() / 2)


def _gflop(budget):
    return f"{budget.flops / 1e9:g} Gflop" if budget.flops is not None else "no limit"


def _codesign_scaled(problem, design, why_not_full, budget, t0):
    """The per-leader co-design where its full Newton system does not fit: restricted to
    T_j = s_j T (:func:`lmi.interior.codesign_barrier.codesign_scaled_barrier`), then chi re-derived
    for those T_j exactly, as the generalised eigenvalue of the consensus reduction (the
    barrier's own chi rests on Cholesky factors whose margin can sit at the rounding level of
    the LMI's norm, below the exact minimum), and certified."""
    key = "codesign_per_leader"
    try:
        chi_b, T_list, st, info = codesign_scaled_barrier(problem, design, margin=MARGIN,
                                                          budget=budget)
    except BarrierError as exc:
        return RungResult.not_run(key, f"{why_not_full}; restricted to T_j = s_j T: {exc}",
                                  seconds=clock.now() - t0, solver="barrier",
                                  solver_status="not run")
    chi_exact = _least_chi_for(problem, design, T_list)
    info.update(barrier_chi=chi_b, chi_exact_for_its_T=chi_exact)
    # a central path cut short by the budget can end above its start (uniform s_j, the
    # paper's T up to scale): the start is then the better feasible point
    start = info["start_T_list"]
    kept = "its last point kept"
    if info.get("not_begun"):      # T_list is its start
        kept = f"its start, uniform s_j, kept: {info['not_begun']}"
    else:
        chi_start = _least_chi_for(problem, design, start)
        if effective_gain(chi_start, start) < effective_gain(chi_exact, T_list):
            info.update(chi_exact_for_its_start=chi_start, last_scalings=info["scalings"],
                        scalings=info["start_scalings"])
            chi_exact, T_list, kept = chi_start, start, (
                "its start, uniform s_j, kept: a lower effective gain than its last point's")
    # the restriction's optimum where its path converged, else what stopped it
    status, limit = PATH_ENDS[st]
    r = certify_codesign(problem, design, key, chi_exact, T_list, f"barrier (T_j = s_j T) {st}",
                         t0, info, status=RungStatus.RESTRICTED if status is RungStatus.OPTIMUM
                         else status, restriction="T_j = s_j T", limit=limit, solver="barrier",
                         wall_clock=st == TIME_BUDGET)
    return r.but(reason=(
        f"{r.reason}; {why_not_full}, so T_j is restricted to s_j T (the paper's T, m + 1 "
        f"variables; barrier {st} after {info['newton_steps']} Newton steps, {kept}) "
        "and chi is the exact minimum for those T_j: a feasible point of the "
        "per-leader co-design, not its optimum"))
