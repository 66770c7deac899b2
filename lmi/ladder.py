"""The chi ladder: bound (16), the LMI rungs, the co-designs, the exact threshold and the chains.

Each rung is a sufficient condition on the coupling gain chi of the
distributed observer (10); each removes one relaxation of the one before, so
their effective gains chi * lambda_max(T^-1) fall towards the exact stability
threshold of W^(chi). Every LMI result is certified a posteriori
(:func:`lmi.certificate.certify`), and every certified chi is re-run through the
distributed loop by a caller-supplied ``rerun`` (see
:func:`ocp.observer.certified_rerun`).
"""

import functools
from dataclasses import dataclass, field, replace

import numpy as np

from ocp import clock
from ocp.errors import NumericalFailure
from ocp.observer import effective_gain, paper_chi_bound, stability_threshold
from ocp.resources import dense_bytes
from ocp.settings import DEFAULTS

from .certificate import certified_closed_form_fixed_T, rung_proof
from .chain import CHAIN_ESCALATE_MAX_DIM, lyapunov_chain
from .chi import lmi_fixed_T, lmi_schur
from .closed_form import closed_form_fixed_T
from .codesign import better_of, codesign
from .codesign_barrier import (barrier_workspace_bytes, newton_fits, newton_size,
                               per_leader_misfit)
from .consensus_lyapunov import INDEPENDENT as CONSENSUS_INDEPENDENT
from .consensus_lyapunov import KEY as CONSENSUS_KEY
from .consensus_lyapunov import MATRIX as CONSENSUS_MATRIX
from .consensus_lyapunov import IDENTITY_RESTRICTION, consensus_lyapunov, identity_codesign
from .rung import RungResult, RungStatus
from .solvers import CODESIGN_SOLVERS, SCALAR_LMI_SOLVERS, resolve_solver
from .split_chain import split_chain

__all__ = ["RUNG_KEYS", "LadderSettings", "ChiLadder", "chi_ladder",
           "ladder_memory_bytes",
           "CHAIN_MARGIN", "paper_T_multiple"]

#: The rungs in ladder order (each <= the previous in effective gain), then the Lyapunov
#: chains, each certifying one design from (1 + CHAIN_MARGIN) x that design's threshold.
RUNG_KEYS = ("paper_bound", "lmi_schur", "lmi_fixed_T", "closed_form_fixed_T", CONSENSUS_KEY,
             "codesign_common", "codesign_per_leader", "exact_threshold", "chain_fixed_T",
             "chain_codesign_common", "chain_codesign_per_leader")

#: The statuses of a ladder whose rungs were not computed.
NOT_COMPUTED = ("not_applicable", "refused")

#: The ladder's peak in dense double arrays of order m(n+m) (:func:`ladder_memory_bytes`).
CHI_DENSE_ARRAYS = DEFAULTS.chi_dense_arrays

#: Relative distance above a design's exact (bisected) threshold from which its chain starts.
CHAIN_MARGIN = DEFAULTS.chain_margin

_CHAIN = "Lyapunov chain"


#: What a rung's solve may raise that is recorded as its failure.
_FAILURES = (NumericalFailure, np.linalg.LinAlgError, ArithmeticError, MemoryError)

_COLUMNS = ("effective_gain", "certified", "seconds", "reason", "solver")


@dataclass(frozen=True)
class LadderSettings:
    """Which rungs run, and the limits they run under (the scenario's ``[lmi]`` table)."""

    enabled: bool = True
    codesign: bool = True
    #: largest m(n+m) of the rungs solved by Clarabel (its dense PSD-cone KKT grows with the
    #: square of the svec dimension); the fixed-T LMI, posed on the (m-1)(n+m) Schur
    #: complement, is given twice this. The barrier's and CVXOPT's rungs are attempted at
    #: every size.
    max_size: int = 64
    #: solver of the co-designs: "auto" (by structure: the barrier method), "barrier" or
    #: "clarabel" (:mod:`lmi.solvers`)
    codesign_solver: str = "auto"
    #: work budget of each co-design by the interior points: the estimated Gflop of their
    #: Newton systems (:func:`lmi.codesign_barrier.newton_flops`), shared by its solves; a
    #: path it stops ends at a strictly feasible iterate, certified or not, and the reason
    #: says so. Counted, not timed, so the same on every machine
    codesign_gflop: float = 300.0
    #: the user's opt-in wall-clock limit of each co-design, in seconds (None: none)
    codesign_seconds: float = None
    #: solver of the one-variable LMIs (Schur, fixed T): "auto" (by structure: the interior
    #: point in one variable), "barrier", "cvxopt", "clarabel" or "scs" (:mod:`lmi.solvers`)
    lmi_solver: str = "auto"
    chain: bool = True
    #: largest m(n+m) of the Lyapunov chains (each link is an eigendecomposition of W; the
    #: default attempts every bundled size, bounded by ``chain_links``)
    chain_max_size: int = 5000
    #: most links of each modal chain (:mod:`lmi.chain`)
    chain_links: int = 400
    #: the user's opt-in wall-clock limit of each modal chain, in seconds (None: none)
    chain_seconds: float = None
    #: the user's opt-in wall-clock limit shared by the chains built in the slow-fast split's
    #: coordinates (:mod:`lmi.split_chain`), in seconds (None: none); where the modal chain
    #: verifies nothing, they are built down from the tail, the paper's T first, each link
    #: lowering the certified chi
    split_chain_seconds: float = None
    #: most links of each such chain: the bound that decides where it stops, the same on
    #: every machine (a chain whose floor lies more links away is not begun)
    split_chain_links: int = 16


def ladder_memory_bytes(problem, settings=LadderSettings()):
    """(bytes, what they are) of the ladder's peak: :data:`CHI_DENSE_ARRAYS` dense arrays of
    order m(n+m) and the largest Kronecker workspace a co-design barrier would accept (it
    refuses one above ``barrier_max_hessian_bytes``, or a Newton system above
    ``barrier_max_newton_dim``)."""
    m, N = problem.m, problem.N
    barrier = 0.0
    if settings.enabled and settings.codesign:
        # the common-T system without the consensus term is set up where the one with it
        # does not fit: its workspace is the same
        barrier = max((barrier_workspace_bytes(m, N, per) for per in (False, True)
                       if newton_fits(m, N, per)), default=0.0)
    what = f"{CHI_DENSE_ARRAYS} dense arrays of order m(n+m) = {m * N}"
    if barrier:
        what += f" and the co-design's Kronecker workspace of {barrier / 2**30:.2f} GiB"
    return dense_bytes(CHI_DENSE_ARRAYS, m * N) + barrier, what


def _certificates(rungs, proofs):
    """``chi.certificate``: for each certified rung, what its point is and the proof that
    W^(chi) is Hurwitz there (its own, or :func:`lmi.certificate.rung_proof`'s in
    ``proofs``)."""
    out = {}
    for r in rungs:
        if not r.certified or r.chi is None or r.proof_of is not None:
            continue
        if r.proof is not None:
            v, matrix, independent = r.proof
        else:
            v, matrix = proofs[r.key]
            independent = ("X > 0 and W^T X + X W < 0 decided by lmi.verify on W(chi) formed "
                           "from the returned chi and T_j alone, not from the LMI's assembly "
                           "or its solver")
        out[r.key] = {"point": r.point, **v.as_dict(),
                      "lyapunov_matrix": matrix, "independent": independent}
    for r in rungs:
        if r.certified and r.proof_of in out:
            shared = out[r.proof_of]
            out[r.key] = {**shared, "point": r.point,
                          "independent": f"{shared['independent']} ({r.proof_of}'s "
                                         "certificate: the same chi and T_j)"}
    return {r.key: out[r.key] for r in rungs if r.key in out}


def _proof_and_rerun_tasks(problem, design, rungs, rerun):
    """{(kind, key): task} of each certified rung with its own point: its
    :func:`lmi.certificate.rung_proof` (where it has none) and its re-run."""
    certified = [r for r in rungs if r.chi is not None and r.certified and r.proof_of is None]
    tasks = {("proof", r.key): functools.partial(rung_proof, problem, design, r.chi, r.T_list,
                                                 r.Y)
             for r in certified if r.proof is None}
    if rerun is not None:
        tasks.update({("rerun", r.key): functools.partial(rerun, r.chi, r.T_list)
                      for r in certified})
    return tasks


def _reruns_and_proofs(problem, design, rungs, rerun, executor, early=None):
    """({key: the distributed loop re-run with a certified rung's chi}, {key: its
    :func:`lmi.certificate.rung_proof`}): each an independent task, handed to ``executor``
    first where it is given, so that it and this process share them; ``early``
    holds the futures of those handed over before (:func:`_hand_off`). A rung that shares
    another's point (``proof_of``) shares its re-run, computed once."""
    early = early or {}
    tasks = {k: fn for k, fn in _proof_and_rerun_tasks(problem, design, rungs, rerun).items()
             if k not in early}
    if executor is None:
        done = {k: fn() for k, fn in tasks.items()}
    else:
        futures = {**early, **{k: executor.submit(fn) for k, fn in tasks.items()}}
        done = {k: f.result() for k, f in futures.items()}
    reruns = {}
    for r in rungs:      # in rung order, so that a shared point's re-run is found
        if r.certified and r.proof_of is None and ("rerun", r.key) in done:
            reruns[r.key] = done[("rerun", r.key)]
        elif r.certified and r.proof_of in reruns:
            reruns[r.key] = reruns[r.proof_of]
    return reruns, {key: v for (kind, key), v in done.items() if kind == "proof"}


@dataclass(frozen=True)
class ChiLadder:
    """Every rung in :data:`RUNG_KEYS` order, the co-designs' own thresholds, the chains and
    the re-runs of the distributed loop with each certified chi."""

    lambda2: float
    rungs: tuple = ()
    codesign_thresholds: dict = field(default_factory=dict)
    chain: dict = field(default_factory=dict)
    codesign_solver: str = None
    rerun: dict = field(default_factory=dict)
    status: str = "ok"
    reason: str = None
    #: per certified rung: point, holds, precision, margin, level, seconds, detail,
    #: lyapunov_matrix, independent (:func:`_certificates`)
    certificate: dict = field(default_factory=dict)
    #: the rungs that the user's opt-in wall-clock limits stopped (empty by default)
    wall_clock_stopped: tuple = ()

    def rung(self, key):
        """The rung named ``key`` (one of :data:`RUNG_KEYS`)."""
        for r in self.rungs:
            if r.key == key:
                return r
        raise KeyError(key)

    @classmethod
    def not_applicable(cls, reason, lambda2, status="not_applicable"):
        """No rung computed: ``status`` "not_applicable" (an assumption fails) or "refused"
        (the ladder would not fit in memory), with the reason."""
        return cls(lambda2, tuple(RungResult(k, status=RungStatus.NOT_RUN) for k in RUNG_KEYS),
                   status=status,
                   reason=reason)

    @property
    def computed(self):
        """Whether the rungs were computed (not not-applicable, not refused)."""
        return self.status not in NOT_COMPUTED

    def to_dict(self):
        """The results.json form: one column dict per attribute, keyed by rung."""
        if not self.computed:
            d = {k: None for k in RUNG_KEYS}
            d.update(status=self.status, reason=self.reason, lambda2=self.lambda2)
            for col in ("effective_gain", "certified", "seconds"):
                d[col] = {k: None for k in RUNG_KEYS}
            return d
        d = {"lambda2": self.lambda2}
        d.update({r.key: r.chi for r in self.rungs})
        for col in _COLUMNS:
            d[col] = {r.key: getattr(r, col) for r in self.rungs}
        d["codesign_thresholds"] = self.codesign_thresholds
        d["chain"] = self.chain
        d["codesign_solver"] = self.codesign_solver
        d["rerun"] = self.rerun
        d["ratio_to_exact_threshold"] = {r.key: r.ratio_to_exact_threshold for r in self.rungs}
        d["certificate"] = self.certificate
        d["wall_clock_stopped"] = list(self.wall_clock_stopped)
        return d

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict` (the Lyapunov matrices are not stored)."""
        if d.get("status") in NOT_COMPUTED:
            return cls.not_applicable(d.get("reason"), d.get("lambda2"), d["status"])
        cols = {c: d.get(c) or {} for c in _COLUMNS + ("ratio_to_exact_threshold",)}
        rungs = tuple(RungResult(k, d.get(k), **{c: cols[c].get(k) for c in cols})
                      for k in RUNG_KEYS)
        return cls(d.get("lambda2"), rungs, d.get("codesign_thresholds") or {},
                   d.get("chain") or {}, d.get("codesign_solver"), d.get("rerun") or {},
                   certificate=d.get("certificate") or {},
                   wall_clock_stopped=tuple(d.get("wall_clock_stopped") or ()))


def _timed(fn):
    t0 = clock.now()
    v = fn()
    return v, clock.now() - t0


def _closed_form_rungs(problem, design, threshold):
    """paper_bound, closed_form_fixed_T and exact_threshold: exact numbers, no certificate."""
    T_list = [design.T] * problem.m
    bound, s_bound = _timed(lambda: paper_chi_bound(design))
    cf, s_cf = _timed(lambda: closed_form_fixed_T(design, problem.N)[0])
    thr = threshold.get("threshold")
    why = "closed form / spectral bisection"
    # where the slow subsystem located the crossing, the record says so
    located = threshold.get("threshold_located_by") or "bisection"
    return {k: RungResult(k, v, effective_gain(v, T_list) if v is not None else None, None, s,
                          why, solver=how, status=RungStatus.OPTIMUM)
            for k, v, s, how in (("paper_bound", bound, s_bound, "closed form"),
                                 ("closed_form_fixed_T", cf, s_cf, "closed form"),
                                 ("exact_threshold", thr, None, located))}


_PER, _COMMON = "codesign_per_leader", "codesign_common"


def _lmi_rungs(problem, design, settings, threshold, progress, executor=None):
    """The LMI rungs, each certified or with the reason it is not (skipped ones say why),
    with each certified co-design's own threshold (:func:`_codesign_rung`): ``(here,
    collect)``, ``here`` the rungs computed here as {key: (RungResult, own threshold or None)}
    and ``collect()`` those computed elsewhere, in the same form.

    ``executor.submit(fn)``, when given, runs ``fn`` elsewhere and returns a future whose
    ``result()`` is its return value: the per-leader co-design, which needs
    nothing of the other rungs, is handed to it first; ``collect`` waits for it. Its own
    threshold is left to the caller, which seeks it only where the rung keeps its point.
    Where its full Newton system does not fit, it is run here after the common-T
    co-design, and only where that one is not certified (:func:`_per_leader_after`)."""
    size = problem.m * problem.N
    cd_solver = resolve_solver(settings.codesign_solver, CODESIGN_SOLVERS)
    lmi_solver = resolve_solver(settings.lmi_solver, SCALAR_LMI_SOLVERS)
    solvers = {"lmi_schur": lmi_solver, "lmi_fixed_T": lmi_solver,
               "codesign_common": cd_solver, "codesign_per_leader": cd_solver}
    fns = {"lmi_schur": lambda: (lmi_schur(problem, design, lmi_solver), None),
           "lmi_fixed_T": lambda: (lmi_fixed_T(problem, design, lmi_solver), None),
           "codesign_common": functools.partial(_codesign_rung, problem, design, False,
                                                cd_solver, settings, threshold),
           # its own threshold is sought once it is known to be kept (it may take the
           # common-T point instead: :func:`_common_point_per_leader`)
           "codesign_per_leader": functools.partial(_codesign_rung, problem, design, True,
                                                    cd_solver, settings,
                                                    threshold, own=False)}

    def skipped(k):
        if not settings.enabled or (k.startswith("codesign") and not settings.codesign):
            return "disabled in [lmi]"
        limit = 2 * settings.max_size if k == "lmi_fixed_T" else settings.max_size
        # Clarabel's cost grows with the square of the svec dimension: it is bounded by size;
        # CVXOPT and the scalar barrier run at every size, the co-design barrier rejects what
        # its workspace cannot hold
        if size > limit and solvers[k] == "clarabel":
            return (f"not attempted: LMI dimension m(n+m) = {size} exceeds the limit {limit} set "
                    f"by [lmi] max_size = {settings.max_size} for Clarabel, whose dense PSD-cone "
                    "KKT system grows with the square of the svec dimension (docs/benchmarks.md)")
        return None

    def rung(k, get, where=""):
        why = skipped(k)
        if why is not None:
            return RungResult.not_run(k, why, solver=solvers[k]), None
        progress(f"LMI {k} ({solvers[k]}){where}")
        try:
            r, th = get()
        except _FAILURES as exc:   # a failed solve is a reported failure, never a traceback
            return RungResult.failure(k, exc, solver=solvers[k]), None
        # the record names the solver that ran ("auto" picks by the co-design's structure)
        return (r.but(solver=r.solver or solvers[k],
                      T_list=r.T_list if k.startswith("codesign") else None),
                th if th is not None and th["threshold"] is not None else None)

    elsewhere, after = {}, _per_leader_after(problem, cd_solver)
    if after is None and executor is not None and skipped(_PER) is None:
        elsewhere[_PER] = executor.submit(fns[_PER])
    here = {k: rung(k, fns[k]) for k in fns if k not in elsewhere and k != _PER}
    if _PER not in elsewhere:
        common = here["codesign_common"][0]
        here[_PER] = (rung(_PER, fns[_PER]) if after is None or not common.certified
                      or skipped(_PER) is not None
                      else (RungResult.not_run(_PER, after, solver=cd_solver,
                                               solver_status="not run"), None))

    def collect():
        return {k: rung(k, f.result, " (submitted)") for k, f in elsewhere.items()}
    return here, collect


def _per_leader_after(problem, solver):
    """Why the per-leader co-design is not run where the common-T one is certified, or None:
    its full Newton system does not fit, so the interior points would restrict T_j to
    s_j T, the paper's T up to one scale per leader, a family near the design the co-designs
    improve on; T_j = T for every leader is a per-leader point, so the common-T co-design's
    certified point is one of the per-leader LMI, and the rung takes it instead
    (:func:`_common_point_per_leader`)."""
    m, N = problem.m, problem.N
    if solver == "clarabel" or newton_fits(m, N, True):
        return None
    return (f"not run: {per_leader_misfit(*newton_size(m, N, True))}, and its restriction "
            "to T_j = s_j T (the paper's T up to one scale per leader) is not run where the "
            "common-T co-design is certified")


def _consensus_rung(problem, design, settings, threshold, progress, executor=None):
    """The paper's T certified for every chi above one value by one Lyapunov matrix
    I (x) Z + 1 1^T (x) Y (:mod:`lmi.consensus_lyapunov`): a function returning its RungResult,
    computed elsewhere meanwhile when ``executor`` is given (as for :func:`_lmi_rungs`)."""
    k = CONSENSUS_KEY
    if not settings.enabled:
        return lambda: RungResult.not_run(k, "disabled in [lmi]")
    fn = functools.partial(consensus_lyapunov, problem, design, threshold.get("threshold"))
    what = "Lyapunov matrix I (x) Z + 1 1^T (x) Y (Riccati elimination)"
    if executor is not None:
        progress(what + " (submitted)")
        get = executor.submit(fn).result
    else:
        def get():
            progress(what)
            return fn()

    def collect():
        try:
            r = get()
        except _FAILURES as exc:
            return RungResult.failure(k, exc, solver="Riccati elimination")
        proof = ((r.checks["verdict"], CONSENSUS_MATRIX, CONSENSUS_INDEPENDENT) if r.certified
                 else None)
        # the paper's T: no T_list, and no consensus term for the ladder's own proof
        return r.but(proof=proof, T_list=None, Y=None)
    return collect


def paper_T_multiple(design, T_list):
    """alpha when every T_j equals alpha T (the paper's T) to 1e-14 of its norm, else None.

    Then blkdiag(T_j^{-1}) = blkdiag(T^{-1}) / alpha, so W^(chi) for T_list is the paper's
    W^(chi / alpha) and its threshold is alpha times the paper's (a co-design stopped at its
    feasible start, the paper's T scaled to T >= I, is such a design)."""
    T = design.T
    alpha = float(np.sum(T_list[0] * T) / np.sum(T * T))
    if not alpha > 0:
        return None
    for Tj in T_list:
        if np.linalg.norm(Tj - alpha * T) > 1e-14 * np.linalg.norm(Tj):
            return None
    return alpha


def _codesign_rung(problem, design, per_leader, solver, settings, threshold, own=True):
    """One co-design within ``settings.codesign_gflop`` (and the user's
    ``codesign_seconds``) and, when it is certified and ``own``, its own exact threshold
    (where its chain starts): (RungResult, {"threshold", "found_by",
    "rounding_band_relative"} or None).
    """
    r = codesign(problem, design, per_leader=per_leader, solver=solver,
                 gflop=settings.codesign_gflop, max_seconds=settings.codesign_seconds)
    if not per_leader:
        r = _with_identity_point(problem, design, r, threshold)
    if not r.certified or not own:
        return r, None
    return r, _own_threshold(problem, design, r.chi, r.T_list, threshold)


def _own_threshold(problem, design, chi, T_list, threshold):
    """{"threshold", "found_by", "rounding_band_relative"} of the design with these T_j,
    certified at ``chi``."""
    alpha = paper_T_multiple(design, T_list)
    if alpha is not None and threshold.get("threshold") is not None:
        # W(chi) is the paper's W(chi / alpha): the same relative rounding band
        return {"threshold": alpha * threshold["threshold"],
                "found_by": f"T_j = {alpha:.6g} x the paper's T, so W(chi) is the paper's "
                            f"W(chi / {alpha:.6g}): {alpha:.6g} x the paper's threshold",
                "rounding_band_relative": threshold.get("rounding_band_relative")}
    # the certified chi proves W^(chi) Hurwitz for these T_j: the scan's ceiling, from which
    # it walks down to the crossing its chain starts from
    th = stability_threshold(problem, design, T_list, ceiling=chi, scan="down")
    return {"threshold": th.get("threshold"), "found_by": "spectral bisection",
            "rounding_band_relative": th.get("rounding_band_relative")}


def _with_identity_point(problem, design, r, threshold):
    """Of the common-T co-design's point ``r`` and its restriction to T = I
    (:func:`lmi.consensus_lyapunov.identity_codesign`, one scalar search where the
    co-design's Newton system in T and Y can stall), the certified one of lower effective
    gain (:func:`lmi.codesign.better_of`). The search starts at the paper design's
    effective gain at its exact threshold (at bound (16) without one)."""
    chi0 = threshold.get("threshold") or paper_chi_bound(design)
    try:
        i = identity_codesign(problem, design, effective_gain(chi0, [design.T]))
    except _FAILURES as exc:
        return r.but(reason=r.reason + f"; restricted to {IDENTITY_RESTRICTION}: "
                            f"{type(exc).__name__}: {exc}"[:300])
    return better_of(r, i, by="effective_gain")


def _common_T_tail(problem, design, T_list, threshold, progress):
    """[(chi, by)]: the consensus Lyapunov matrix's certified chi for a co-design whose T_j
    are one T, as a tail for its chain; tried only up to the size at which the chains
    escalate their proofs (beyond it their links do not verify near the threshold, and the
    search and proof would cost their time for nothing)."""
    if (problem.m * problem.N > CHAIN_ESCALATE_MAX_DIM
            or not all(np.array_equal(T, T_list[0]) for T in T_list)):
        return []
    progress("Lyapunov matrix I (x) Z + 1 1^T (x) Y for the common-T co-design's T")
    try:
        c = consensus_lyapunov(problem, design, threshold, T=T_list[0])
    except _FAILURES:
        return []
    return [(c.chi, CONSENSUS_KEY)] if c.certified else []


@dataclass(frozen=True)
class _Tail:
    """A chain's tail: the lowest certified chi from which a structured certificate proves
    every larger chi, what proved it, and the rung whose chi and certificate it is (None
    where it is not a rung's)."""

    chi: float
    by: str
    rung: str = None


def _chain_tail(problem, design, base, threshold, lmis, own_thresholds, consensus, progress):
    """(:class:`_Tail`, the design's threshold and its relative rounding band, T_list, why
    there is no tail)."""
    if base == "fixed_T":
        # the paper's T: the lower of the certified closed form of (14) and the consensus
        # Lyapunov matrix's chi (both prove every chi above them)
        closed = certified_closed_form_fixed_T(problem, design)
        tails = [(t.chi, by, key) for t, by, key in ((closed, "closed form of (14)", None),
                                                     (consensus, CONSENSUS_KEY, CONSENSUS_KEY))
                 if t.certified and t.chi]
        thr_k, T_list = threshold, None
        why = f"no certified tail: the closed form of (14) did not pass its check ({closed.reason})"
    else:
        r = lmis[base]
        thr_k, T_list = own_thresholds.get(base, {}), r.T_list
        tails = [(r.chi, f"{base} LMI", base)] if r.certified else []
        if base == "codesign_common" and tails and thr_k.get("threshold"):
            tails += [(chi, by, None) for chi, by in
                      _common_T_tail(problem, design, T_list, thr_k["threshold"], progress)]
        why = f"no certified {base} LMI to end the chain on"
    tail, by, key = min(tails, key=lambda t: t[0]) if tails else (None, None, None)
    return (_Tail(tail, by, key), thr_k.get("threshold"), thr_k.get("rounding_band_relative"),
            T_list, why)


#: The designs that get a chain: the paper's T and the two co-designs.
CHAIN_BASES = ("fixed_T", "codesign_common", "codesign_per_leader")


class SharedBudget:
    """What the chains in the split's coordinates share: ``max_links`` each, and the user's
    opt-in ``seconds`` (None: no limit), each chain taking what it spent; ``least`` is the
    least one costs to be of use, once one has measured it (0 before). ``modal_hopeless`` is
    why no further modal chain is tried, once one at a size where its ends cannot escalate
    beyond double-double verified no link (None before)."""

    def __init__(self, seconds=None, max_links=16):
        self.left = None if seconds is None else float(seconds)
        #: most links of each chain
        self.max_links = int(max_links)
        self.least = 0.0
        self.modal_hopeless = None
        #: whether the user's limit kept a chain from being begun
        self.clock_stopped = False
        #: seconds per link of the last chain that built one (None before)
        self.per_link = None

    def spend(self, seconds, least=None, per_link=None):
        if self.left is not None:
            self.left -= float(seconds)
        if least is not None:
            self.least = max(self.least, float(least))
        if per_link is not None:
            self.per_link = float(per_link)


def _split_chain(problem, design, base, tail, floor, T_list, budget, modal_why, progress):
    """(ChainResult, reason) of :func:`lmi.split_chain.split_chain` for a design whose modal
    chain verified nothing (``modal_why``), within what is left of ``budget``; (None, why)
    where it proves no link or no budget is left."""
    if budget.left is not None and budget.left <= budget.least:
        budget.clock_stopped = True
        return None, (f"{modal_why}; no chain in the split's coordinates: {budget.left:.0f} s "
                      f"of the user's [lmi] split_chain_seconds were left, below the "
                      f"{budget.least:.0f} s its first link took in an earlier chain")
    progress(f"Lyapunov chain for {base} in the slow-fast split's coordinates, down from "
             f"its tail")
    try:
        c = split_chain(problem, design, tail, floor, T_list, time_budget=budget.left,
                        max_links=budget.max_links, link_seconds=budget.per_link)
    except _FAILURES as exc:
        return None, (f"{modal_why}; in the split's coordinates: numerical failure: "
                      f"{type(exc).__name__}: {exc}")[:400]
    budget.spend(c.seconds, c.checks.get("first_link_seconds"), c.checks.get("link_seconds"))
    budget.clock_stopped = budget.clock_stopped or bool(c.checks.get("wall_clock"))
    if not c.certified:
        return None, f"{modal_why}; in the split's coordinates: {c.reason}"
    return c, f"{c.reason} (the modal chain: {modal_why})"


def _modal_chain(problem, design, base, tail, thr_k, band, T_list, settings, progress):
    """(ChainResult or None, reason) of :func:`lmi.chain.lyapunov_chain` from 1.01 x the
    design's threshold ``thr_k``, unless that start lies inside the rounding ``band``."""
    if band is not None and band >= CHAIN_MARGIN:
        # the first link needs W(start) decidably Hurwitz in double: not inside the band
        return None, (
            f"not attempted: its start, {1 + CHAIN_MARGIN:g} x the design's threshold, "
            f"lies inside the band (+-{band:.2g} relative, measured at the threshold) "
            "where double precision does not decide the sign of W(chi)'s spectral "
            "abscissa, so no link can be verified there")
    progress(f"Lyapunov chain for {base} from {1 + CHAIN_MARGIN:g} x its threshold")
    try:
        c = lyapunov_chain(problem, design, thr_k * (1 + CHAIN_MARGIN), tail, T_list,
                           max_links=settings.chain_links, time_budget=settings.chain_seconds)
    except _FAILURES as exc:
        return None, f"numerical failure: {type(exc).__name__}: {exc}"[:400]
    return c, c.reason


def _links(problem, design, base, tail, thr_k, band, T_list, settings, split_budget,
           progress):
    """(ChainResult or None, reason, whether the user's wall-clock limit stopped either): the
    modal chain from 1.01 x the design's threshold ``thr_k`` up to ``tail``, and where it
    verifies nothing, the split one down from it."""
    size = problem.m * problem.N
    split_budget.clock_stopped = False
    if split_budget.modal_hopeless:
        c, why = None, split_budget.modal_hopeless
    else:
        c, why = _modal_chain(problem, design, base, tail, thr_k, band, T_list, settings,
                              progress)
        split_budget.clock_stopped = c is not None and bool(c.checks.get("wall_clock"))
        if c is not None and not c.links and size > CHAIN_ESCALATE_MAX_DIM:
            # the co-designs' first links meet the same dimension and the same limit of
            # precision: they are not tried
            split_budget.modal_hopeless = (
                f"not attempted: at m(n+m) = {size}, where its ends are decided in "
                f"double-double at most, the modal chain of {base} verified no link")
    if c is None or not c.links:   # the modal chain verified nothing
        split, why = _split_chain(problem, design, base, tail, thr_k * (1 + CHAIN_MARGIN),
                                  T_list, split_budget, why, progress)
        c = split or c
    return c, why, split_budget.clock_stopped


def _chain_rungs(problem, design, settings, threshold, lmis, own_thresholds, consensus,
                 progress, bases=CHAIN_BASES, split_budget=None):
    """Each design of ``bases`` certified from 1.01 x its own threshold up to a certified
    tail (``consensus``: the paper's T's consensus Lyapunov rung, a tail for its chain) by
    modal links (:mod:`lmi.chain`); where they verify nothing, down from the tail by links in
    the split's coordinates (:mod:`lmi.split_chain`) within ``split_budget``
    (:class:`SharedBudget`, default ``settings.split_chain_seconds``)."""
    size = problem.m * problem.N
    if split_budget is None:
        split_budget = SharedBudget(settings.split_chain_seconds, settings.split_chain_links)
    rungs, chains, chain_chi = {}, {}, {}
    for base in bases:
        k = "chain_" + base
        if not settings.chain:
            rungs[k] = RungResult.not_run(k, "disabled in [lmi]", solver=_CHAIN)
            continue
        if size > settings.chain_max_size:
            rungs[k] = RungResult.not_run(k, solver=_CHAIN, reason=(
                f"not attempted: m(n+m) = {size} exceeds [lmi] chain_max_size = "
                f"{settings.chain_max_size} (each link is an eigen-decomposition of W)"))
            continue
        tail, thr_k, band, T_list, why = _chain_tail(
            problem, design, base, threshold, lmis, own_thresholds, consensus, progress)
        if tail.chi is None:
            rungs[k] = RungResult(k, certified=False, reason=why, solver=_CHAIN,
                                  status=RungStatus.FAILED)
            continue
        if thr_k is None:
            rungs[k] = RungResult(k, certified=False, solver=_CHAIN, status=RungStatus.FAILED, reason=(
                "the design's exact threshold was not found, so there is nowhere to start"))
            continue
        clocked = False
        if tail.chi <= thr_k * (1 + CHAIN_MARGIN):
            c, why = None, (f"none needed: its tail is below {1 + CHAIN_MARGIN:g} x the "
                            "design's threshold")
        else:
            c, why, clocked = _links(problem, design, base, tail.chi, thr_k, band, T_list,
                                     settings, split_budget, progress)
        eff = effective_gain(tail.chi if c is None or c.chi is None else c.chi,
                             T_list or [design.T] * problem.m)
        if (c is None or not c.links) and tail.rung is not None:
            # no link below the tail: the tail's own certificate is the design's chain
            ratio = tail.chi / thr_k if thr_k else None     # a threshold of 0: W(0) Hurwitz
            rungs[k] = RungResult(k, tail.chi, eff, True, 0.0 if c is None else c.seconds, (
                f"no link below its tail ({why}): the tail alone, {tail.by}, certifies every "
                f"chi above {tail.chi:.6g}"
                + ("" if ratio is None else f", {ratio:.4g} x the design's threshold")),
                solver=_CHAIN, status=RungStatus.OPTIMUM, T_list=T_list, proof_of=tail.rung,
                wall_clock=clocked)
            chains[k] = {"start": None if c is None else c.start, "tail": tail.chi,
                         "tail_by": tail.by, "intervals": [],
                         **({} if c is None else c.checks), "links": 0,
                         "covered_to": tail.chi, "ratio_to_own_threshold": ratio}
            chain_chi[base] = tail.chi
            continue
        if c is None:
            rungs[k] = RungResult(k, certified=False, solver=_CHAIN, reason=why,
                                  status=RungStatus.FAILED, wall_clock=clocked)
            continue
        rungs[k] = RungResult(k, c.chi, eff if c.chi is not None else None, c.certified,
                              c.seconds, why, solver=_CHAIN, T_list=T_list, proof=c.proof,
                              status=RungStatus.OPTIMUM if c.certified else RungStatus.FAILED,
                           wall_clock=clocked)
        chains[k] = {"start": c.start, "tail": c.tail, "tail_by": tail.by,
                     "intervals": [list(lk) for lk in c.links],
                     **c.checks,
                     "ratio_to_own_threshold": c.chi / thr_k if c.chi and thr_k else None}
        chain_chi[base] = c.chi
    return rungs, chains, chain_chi


def _common_point_per_leader(lmis, own):
    """Where the common-T co-design's certified effective gain is below the per-leader one's
    (or the per-leader one is not certified), the per-leader rung takes that point: T_j = T
    for every leader is a point of the per-leader LMI, so its optimum is no higher. The
    per-leader solve's own result stays in the reason."""
    p, c = lmis.get(_PER), lmis.get(_COMMON)
    if (p is None or c is None or p.proof_of is not None or not c.certified
            or c.effective_gain is None):
        return
    if p.certified and p.effective_gain is not None and p.effective_gain <= c.effective_gain:
        return
    found = ("" if p.status is RungStatus.NOT_RUN else
             f" (effective gain {p.effective_gain:.6g}, certified)" if p.certified
             else " (not certified)")
    lmis[_PER] = c.but(key=_PER, seconds=p.seconds, reason=(
        f"the common-T co-design's point (T_j = T for every leader is a per-leader point), "
        f"effective gain {c.effective_gain:.6g}: {c.reason}; the {p.solver or 'per-leader'} "
        f"method: {p.reason}{found}"), proof=None, proof_of=_COMMON,
        wall_clock=c.wall_clock or p.wall_clock)
    if _COMMON in own:
        own[_PER] = own[_COMMON]


def _shared_chain(lmis, chain_rungs, chains, chain_chi):
    """The per-leader co-design's chain where it took the common-T point: the common one's."""
    k, kc = "chain_" + _PER, "chain_" + _COMMON
    p = lmis.get(_PER)
    if p is None or p.proof_of != _COMMON or k in chain_rungs or kc not in chain_rungs:
        return
    r = chain_rungs[kc]
    chain_rungs[k] = RungResult(k, r.chi, r.effective_gain, r.certified, 0.0,
                                f"the common-T co-design's chain (the same design): {r.reason}",
                                solver=r.solver, status=r.status, T_list=r.T_list,
                                proof_of=kc if r.certified else None, wall_clock=r.wall_clock)
    if kc in chains:
        chains[k] = chains[kc]
    if _COMMON in chain_chi:
        chain_chi[_PER] = chain_chi[_COMMON]


#: The rungs whose proofs and re-runs are handed to the executor as soon as they are computed
#: (no later step replaces their points), so that it takes them while it would otherwise
#: wait for the chains.
_EARLY = ("lmi_schur", "lmi_fixed_T", _COMMON)


def _hand_off(problem, design, lmis, rerun, executor, early):
    """Submit the proof and re-run tasks of the :data:`_EARLY` rungs in ``lmis`` (as
    :func:`_reruns_and_proofs` would at the end) into ``early``."""
    if executor is None:
        return
    rungs = [lmis[k] for k in _EARLY if k in lmis]
    for k, fn in _proof_and_rerun_tasks(problem, design, rungs, rerun).items():
        early.setdefault(k, executor.submit(fn))


def _lmi_and_chain_rungs(problem, design, settings, threshold, progress, executor, rerun=None,
                         early=None):
    """The LMI and consensus rungs, the co-designs' own thresholds and the chains: (rungs,
    own thresholds, chain rungs, chains, chain chi). The chains of the designs computed here
    are built while the ``executor`` finishes the others; the :data:`_EARLY` rungs'
    proofs and re-runs are handed to it before them, into ``early``."""
    # handed to the executor first: it runs while the LMI rungs run here
    consensus = _consensus_rung(problem, design, settings, threshold, progress, executor)
    here, collect = _lmi_rungs(problem, design, settings, threshold, progress, executor)
    lmis, own = {}, {}
    chain_rungs, chains, chain_chi = {}, {}, {}
    split_budget = SharedBudget(settings.split_chain_seconds, settings.split_chain_links)

    def build(bases):
        r, c, x = _chain_rungs(problem, design, settings, threshold, lmis, own,
                               lmis.get(CONSENSUS_KEY), progress, bases, split_budget)
        chain_rungs.update(r)
        chains.update(c)
        chain_chi.update(x)
    for done in (here, collect):
        done = done() if callable(done) else done
        lmis.update({k: r for k, (r, _th) in done.items()})
        own.update({k: th for k, (_r, th) in done.items() if th is not None})
        _common_point_per_leader(lmis, own)
        _hand_off(problem, design, lmis, rerun, executor, {} if early is None else early)
        p = lmis.get(_PER)
        if p is not None and p.proof_of is None and p.certified and _PER not in own:
            progress("the per-leader co-design's own threshold")
            found = _own_threshold(problem, design, p.chi, p.T_list, threshold)
            if found["threshold"] is not None:
                own[_PER] = found
        # a per-leader rung at the common-T point shares that design's chain
        ready = [b for b in CHAIN_BASES if "chain_" + b not in chain_rungs
                 and (b == "fixed_T" or b in lmis and lmis[b].proof_of != _COMMON)]
        # the paper's T's chain ends on the consensus rung (submitted): the others first
        build([b for b in ready if b != "fixed_T"])
        if CONSENSUS_KEY not in lmis:
            lmis[CONSENSUS_KEY] = consensus()
        build([b for b in ready if b == "fixed_T"])
        _shared_chain(lmis, chain_rungs, chains, chain_chi)
    chains = {k: chains[k] for k in ("chain_" + b for b in CHAIN_BASES) if k in chains}
    return lmis, own, chain_rungs, chains, chain_chi


def chi_ladder(problem, design, threshold, settings=LadderSettings(), rerun=None,
               progress=lambda _msg: None, executor=None):
    """Every rung of the chi ladder for ``design`` (the paper's observer of Section 5).

    Parameters
    ----------
    problem : ocp.PatternProblem
    design : ocp.observer.ObserverDesign
    threshold : dict
        :func:`ocp.observer.stability_threshold` of the paper's design.
    settings : LadderSettings
    rerun : callable (chi, T_list) -> dict, optional
        Re-runs the distributed loop with a certified chi; its dicts are kept by rung.
    progress : callable (str) -> None
    executor : object with ``submit(fn)`` returning a future, optional
        ``concurrent.futures``-style: the per-leader co-design, the consensus rung and the
        proofs and re-runs are submitted to it, and run elsewhere while the other rungs run
        here (None: every rung runs here, in ladder order). The result is the same either
        way.
    Returns
    -------
    ChiLadder
        Not applicable (with the reason) for a single leader, where L_1 = 0.
    """
    if problem.m == 1:
        return ChiLadder.not_applicable(
            "a single leader: L_1 = 0, so chi multiplies nothing and there is no chi "
            "condition to bound or tighten", problem.lambda2)
    rungs = _closed_form_rungs(problem, design, threshold)
    early = {}
    lmis, own_found, chain_rungs, chains, chain_chi = _lmi_and_chain_rungs(
        problem, design, settings, threshold, progress, executor, rerun, early)
    rungs.update(lmis)
    rungs.update(chain_rungs)
    own = {k: th["threshold"] for k, th in own_found.items()}
    thresholds = {}
    for k, th in own.items():
        if th:
            thresholds[k] = {"threshold": th,
                             "effective_gain": effective_gain(th, lmis[k].T_list),
                             "found_by": own_found[k]["found_by"]}
            if k in chain_chi:
                thresholds[k]["chain_chi"] = chain_chi[k]
    exact = rungs["exact_threshold"].chi
    ordered = []
    for k in RUNG_KEYS:
        r = rungs[k]
        ratio = r.chi / exact if r.chi is not None and exact else None
        ordered.append(replace(r, ratio_to_exact_threshold=ratio))
    progress("re-running the distributed loop and verifying every certified rung (lmi.verify)"
             + ("" if executor is None else ", shared with the executor"))
    reruns, proofs = _reruns_and_proofs(problem, design, ordered, rerun, executor, early)
    return ChiLadder(problem.lambda2, tuple(ordered), thresholds, chains,
                     resolve_solver(settings.codesign_solver, CODESIGN_SOLVERS), reruns,
                     certificate=_certificates(ordered, proofs),
                     wall_clock_stopped=tuple(r.key for r in ordered if r.wall_clock))
