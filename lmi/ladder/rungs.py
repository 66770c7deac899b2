"""The rungs of the ladder below the chains: each a function of one :class:`LadderContext`
that returns one :class:`lmi.rung.RungResult`.

:data:`REGISTRY` names them: the one-variable LMIs (15) and (14), the consensus Lyapunov
rung and the two co-designs. The closed forms (the bound (16), the closed form of (14) and
the exact threshold) are exact numbers: :func:`closed_form_rungs` gives them together.
"""

import functools

from ocp import clock
from ocp.observer import effective_gain, paper_chi_bound

from .chi import lmi_fixed_T, lmi_schur
from ..closed_form import closed_form_fixed_T
from .codesign import better_of, codesign, optimum_by_gap
from ..interior.codesign_barrier import newton_fits, newton_size, per_leader_misfit
from .consensus_lyapunov import INDEPENDENT as CONSENSUS_INDEPENDENT
from .consensus_lyapunov import KEY as CONSENSUS_KEY
from .consensus_lyapunov import MATRIX as CONSENSUS_MATRIX
from .consensus_lyapunov import IDENTITY_RESTRICTION, consensus_lyapunov, identity_codesign
from ..rung import RungResult, RungStatus
from .context import FAILURES, own_threshold

__all__ = ["REGISTRY", "PER_LEADER", "COMMON", "closed_form_rungs", "lmi_rungs",
           "consensus_rung", "codesign_rung", "common_point_per_leader"]

PER_LEADER, COMMON = "codesign_per_leader", "codesign_common"


def _timed(fn):
    t0 = clock.now()
    v = fn()
    return v, clock.now() - t0


def closed_form_rungs(ctx):
    """paper_bound, closed_form_fixed_T and exact_threshold: exact numbers, no certificate."""
    problem, design, threshold = ctx.problem, ctx.design, ctx.threshold
    T_list = [design.T] * problem.m
    bound, s_bound = _timed(lambda: paper_chi_bound(design))
    cf, s_cf = _timed(lambda: closed_form_fixed_T(design, problem.N)[0])
    why = "closed form / spectral bisection"
    # where the slow subsystem located the crossing, the record says so
    located = threshold.threshold_located_by or "bisection"
    return {k: RungResult(k, v, effective_gain(v, T_list) if v is not None else None, None, s,
                          why, solver=how, status=RungStatus.OPTIMUM)
            for k, v, s, how in (("paper_bound", bound, s_bound, "closed form"),
                                 ("closed_form_fixed_T", cf, s_cf, "closed form"),
                                 ("exact_threshold", threshold.threshold, None, located))}


def lmi_schur_rung(ctx):
    """The Schur-complement condition (15) for the paper's T (:func:`lmi.ladder.chi.lmi_schur`)."""
    return lmi_schur(ctx.problem, ctx.design, ctx.lmi_solver)


def lmi_fixed_T_rung(ctx):
    """The LMI (14) for the paper's T (:func:`lmi.ladder.chi.lmi_fixed_T`)."""
    return lmi_fixed_T(ctx.problem, ctx.design, ctx.lmi_solver)


def codesign_common_rung(ctx):
    """The common-T co-design and its own threshold (:func:`codesign_rung`)."""
    return codesign_rung(ctx, False)


def codesign_per_leader_rung(ctx):
    """The per-leader co-design; its own threshold is sought once the rung is known to keep
    its point (it may take the common-T point instead: :func:`common_point_per_leader`)."""
    return codesign_rung(ctx, True, own=False)


def consensus_rung(ctx):
    """The paper's T certified for every chi above one value by one Lyapunov matrix
    I (x) Z + 1 1^T (x) Y (:mod:`lmi.ladder.consensus_lyapunov`)."""
    r = consensus_lyapunov(ctx.problem, ctx.design, ctx.threshold.threshold)
    proof = ((r.checks["verdict"], CONSENSUS_MATRIX, CONSENSUS_INDEPENDENT) if r.certified
             else None)
    # the paper's T: no T_list, and no consensus term for the ladder's own proof
    return r.but(proof=proof, T_list=None, Y=None)


#: The rungs that need nothing of one another, by key: each ``fn(ctx) -> RungResult``.
REGISTRY = {"lmi_schur": lmi_schur_rung, "lmi_fixed_T": lmi_fixed_T_rung,
            COMMON: codesign_common_rung, PER_LEADER: codesign_per_leader_rung,
            CONSENSUS_KEY: consensus_rung}


def _skipped(ctx, k, solver):
    """Why rung ``k`` is not run under the settings, or None."""
    settings = ctx.settings
    if not settings.enabled or (k.startswith("codesign") and not settings.codesign):
        return "disabled in [lmi]"
    limit = 2 * settings.max_size if k == "lmi_fixed_T" else settings.max_size
    # Clarabel's cost grows with the square of the svec dimension: it is bounded by size;
    # CVXOPT and the scalar barrier run at every size, the co-design barrier rejects what
    # its workspace cannot hold
    if ctx.size > limit and solver == "clarabel":
        return (f"not attempted: LMI dimension m(n+m) = {ctx.size} exceeds the limit {limit} "
                f"set by [lmi] max_size = {settings.max_size} for Clarabel, whose dense "
                "PSD-cone KKT system grows with the square of the svec dimension "
                "(docs/benchmarks.md)")
    return None


def _solved(ctx, k, solver, get, where=""):
    """Rung ``k`` from ``get()`` (its registry function, or a future's result): skipped,
    failed or solved, each a RungResult."""
    why = _skipped(ctx, k, solver)
    if why is not None:
        return RungResult.not_run(k, why, solver=solver)
    ctx.progress(f"LMI {k} ({solver}){where}")
    try:
        r = get()
    except FAILURES as exc:   # a failed solve is a reported failure, never a traceback
        return RungResult.failure(k, exc, solver=solver)
    # the record names the solver that ran ("auto" picks by the co-design's structure)
    return r.but(solver=r.solver or solver, T_list=r.T_list if k.startswith("codesign") else None)


def lmi_rungs(ctx):
    """The LMI rungs, each certified or with the reason it is not (skipped ones say why), a
    certified common-T co-design with its own threshold: ``(here, collect)``, ``here`` the
    rungs computed here as {key: RungResult} and ``collect()`` those submitted to
    ``ctx.executor``, in the same form.

    The per-leader co-design, which needs nothing of the other rungs, is submitted first;
    ``collect`` waits for it. Where its full Newton system does not fit, it is run here
    after the common-T co-design, and only where that one is not certified
    (:func:`_per_leader_after`)."""
    cd_solver, lmi_solver = ctx.codesign_solver, ctx.lmi_solver
    solvers = {"lmi_schur": lmi_solver, "lmi_fixed_T": lmi_solver,
               COMMON: cd_solver, PER_LEADER: cd_solver}
    elsewhere, after = {}, _per_leader_after(ctx.problem, cd_solver)
    if after is None and ctx.executor is not None and _skipped(ctx, PER_LEADER, cd_solver) is None:
        elsewhere[PER_LEADER] = ctx.executor.submit(functools.partial(REGISTRY[PER_LEADER], ctx))
    here = {k: _solved(ctx, k, solvers[k], functools.partial(REGISTRY[k], ctx))
            for k in solvers if k != PER_LEADER}
    if PER_LEADER not in elsewhere:
        here[PER_LEADER] = (
            _solved(ctx, PER_LEADER, cd_solver, functools.partial(REGISTRY[PER_LEADER], ctx))
            if after is None or not here[COMMON].certified
            or _skipped(ctx, PER_LEADER, cd_solver) is not None
            else RungResult.not_run(PER_LEADER, after, solver=cd_solver, solver_status="not run"))

    def collect():
        return {k: _solved(ctx, k, solvers[k], f.result, " (submitted)")
                for k, f in elsewhere.items()}
    return here, collect


def _per_leader_after(problem, solver):
    """Why the per-leader co-design is not run where the common-T one is certified, or None:
    its full Newton system does not fit, so the interior points would restrict T_j to
    s_j T, the paper's T up to one scale per leader, a family near the design the co-designs
    improve on; T_j = T for every leader is a per-leader point, so the common-T co-design's
    certified point is one of the per-leader LMI, and the rung takes it instead
    (:func:`common_point_per_leader`)."""
    m, N = problem.m, problem.N
    if solver == "clarabel" or newton_fits(m, N, True):
        return None
    return (f"not run: {per_leader_misfit(*newton_size(m, N, True))}, and its restriction "
            "to T_j = s_j T (the paper's T up to one scale per leader) is not run where the "
            "common-T co-design is certified")


def submitted_consensus_rung(ctx):
    """The consensus rung (:func:`consensus_rung`) as a function returning its RungResult,
    computed meanwhile by ``ctx.executor`` where there is one."""
    k = CONSENSUS_KEY
    if not ctx.settings.enabled:
        return lambda: RungResult.not_run(k, "disabled in [lmi]")
    fn = functools.partial(REGISTRY[k], ctx)
    what = "Lyapunov matrix I (x) Z + 1 1^T (x) Y (Riccati elimination)"
    if ctx.executor is not None:
        ctx.progress(what + " (submitted)")
        get = ctx.executor.submit(fn).result
    else:
        def get():
            ctx.progress(what)
            return fn()

    def collect():
        try:
            return get()
        except FAILURES as exc:
            return RungResult.failure(k, exc, solver="Riccati elimination")
    return collect


def codesign_rung(ctx, per_leader, own=True):
    """One co-design within ``codesign_gflop`` (and the user's ``codesign_seconds``) with,
    when it is certified and ``own``, its own exact threshold (where its chain starts)."""
    settings = ctx.settings
    r = codesign(ctx.problem, ctx.design, per_leader=per_leader, solver=ctx.codesign_solver,
                 gflop=settings.codesign_gflop, max_seconds=settings.codesign_seconds)
    if not per_leader:
        r = _with_identity_point(ctx, r)
    if not r.certified or not own:
        return r
    return r.but(own_threshold=own_threshold(ctx, r.chi, r.T_list))


def _with_identity_point(ctx, r):
    """Of the common-T co-design's point ``r`` and its restriction to T = I
    (:func:`lmi.ladder.consensus_lyapunov.identity_codesign`, one scalar search where the
    co-design's Newton system in T and Y can stall), the certified one of lower effective
    gain (:func:`lmi.ladder.codesign.better_of`). The search starts at the paper design's
    effective gain at its exact threshold (at bound (16) without one)."""
    design = ctx.design
    chi0 = ctx.threshold.threshold or paper_chi_bound(design)
    try:
        i = identity_codesign(ctx.problem, design, effective_gain(chi0, [design.T]))
    except FAILURES as exc:
        return r.but(reason=r.reason + f"; restricted to {IDENTITY_RESTRICTION}: "
                            f"{type(exc).__name__}: {exc}"[:300])
    return better_of(r, i, by="effective_gain")


def common_point_per_leader(lmis):
    """Where the common-T co-design's certified effective gain is below the per-leader one's
    (or the per-leader one is not certified), the per-leader rung takes that point, and its
    own threshold: T_j = T for every leader is a point of the per-leader LMI, so its optimum
    is no higher. The per-leader solve's own result stays in the reason."""
    p, c = lmis.get(PER_LEADER), lmis.get(COMMON)
    if (p is None or c is None or p.proof_of is not None or not c.certified
            or c.effective_gain is None):
        return
    if p.certified and p.effective_gain is not None and p.effective_gain <= c.effective_gain:
        return
    found = ("" if p.status is RungStatus.NOT_RUN else
             f" (effective gain {p.effective_gain:.6g}, certified)" if p.certified
             else " (not certified)")
    # the per-leader problem's own dual bound decides whether this point is its optimum
    lmis[PER_LEADER] = optimum_by_gap(c.but(key=PER_LEADER, seconds=p.seconds, reason=(
        f"the common-T co-design's point (T_j = T for every leader is a per-leader point), "
        f"effective gain {c.effective_gain:.6g}: {c.reason}; the {p.solver or 'per-leader'} "
        f"method: {p.reason}{found}"), proof=None, proof_of=COMMON,
        wall_clock=c.wall_clock or p.wall_clock, dual_bound=p.dual_bound))
