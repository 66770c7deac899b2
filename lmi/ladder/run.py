"""The ladder's order: the rungs, the co-designs' own thresholds, the chains, then every
certified rung's proof and re-run (:func:`chi_ladder`)."""

import functools
from dataclasses import replace

from ocp.observer import effective_gain

from ..proofs.certificate import rung_proof
from ..proofs.dual_bound import DualBound
from .consensus_lyapunov import KEY as CONSENSUS_KEY
from .chain_rungs import CHAIN_BASES, SharedBudget, chain_rungs, shared_chain
from .context import LadderContext, own_threshold
from .record import RUNG_KEYS, ChiLadder, certificates
from .rungs import (COMMON, PER_LEADER, closed_form_rungs, common_point_per_leader, lmi_rungs,
                    submitted_consensus_rung)
from .settings import LadderSettings

__all__ = ["chi_ladder"]

#: The rungs whose proofs and re-runs are handed to the executor as soon as they are computed
#: (no later step replaces their points), so that it takes them while it would otherwise
#: wait for the chains.
_EARLY = ("lmi_schur", "lmi_fixed_T", COMMON)


def _proof_and_rerun_tasks(ctx, rungs):
    """{(kind, key): task} of each certified rung with its own point: its
    :func:`lmi.proofs.certificate.rung_proof` (where it has none) and its re-run."""
    certified = [r for r in rungs if r.chi is not None and r.certified and r.proof_of is None]
    tasks = {("proof", r.key): functools.partial(rung_proof, ctx.problem, ctx.design, r.chi,
                                                 r.T_list, r.Y)
             for r in certified if r.proof is None}
    if ctx.rerun is not None:
        tasks.update({("rerun", r.key): functools.partial(ctx.rerun, r.chi, r.T_list)
                      for r in certified})
    return tasks


def _reruns_and_proofs(ctx, rungs, early):
    """({key: the distributed loop re-run with a certified rung's chi}, {key: its
    :func:`lmi.proofs.certificate.rung_proof`}): each an independent task, submitted to the
    executor where there is one, so that it and this process share them; ``early`` holds
    the futures of those submitted before (:func:`_hand_off`). A rung that shares another's
    point (``proof_of``) shares its re-run, computed once."""
    tasks = {k: fn for k, fn in _proof_and_rerun_tasks(ctx, rungs).items() if k not in early}
    if ctx.executor is None:
        done = {k: fn() for k, fn in tasks.items()}
    else:
        futures = {**early, **{k: ctx.executor.submit(fn) for k, fn in tasks.items()}}
        done = {k: f.result() for k, f in futures.items()}
    reruns = {}
    for r in rungs:      # in rung order, so that a shared point's re-run is found
        if r.certified and r.proof_of is None and ("rerun", r.key) in done:
            reruns[r.key] = done[("rerun", r.key)]
        elif r.certified and r.proof_of in reruns:
            reruns[r.key] = reruns[r.proof_of]
    return reruns, {key: v for (kind, key), v in done.items() if kind == "proof"}


def _hand_off(ctx, lmis, early):
    """Submit the proof and re-run tasks of the :data:`_EARLY` rungs in ``lmis`` (as
    :func:`_reruns_and_proofs` would at the end) into ``early``."""
    if ctx.executor is None:
        return
    rungs = [lmis[k] for k in _EARLY if k in lmis]
    for k, fn in _proof_and_rerun_tasks(ctx, rungs).items():
        early.setdefault(k, ctx.executor.submit(fn))


def _lmi_and_chain_rungs(ctx, early):
    """The LMI and consensus rungs (with the co-designs' own thresholds) and the chains:
    (rungs, chain rungs, chains, chain chi). The chains of the designs computed here are
    built while the executor finishes the others; the :data:`_EARLY` rungs' proofs and
    re-runs are submitted before them, into ``early``."""
    # submitted first: it runs while the LMI rungs run here
    consensus = submitted_consensus_rung(ctx)
    here, collect = lmi_rungs(ctx)
    lmis, found, chains, chain_chi = {}, {}, {}, {}
    split_budget = SharedBudget(ctx.settings.split_chain_seconds, ctx.settings.split_chain_links)

    def build(bases):
        r, c, x = chain_rungs(ctx, lmis, lmis.get(CONSENSUS_KEY), bases, split_budget)
        found.update(r)
        chains.update(c)
        chain_chi.update(x)
    for done in (here, collect):
        lmis.update(done() if callable(done) else done)
        common_point_per_leader(lmis)
        _hand_off(ctx, lmis, early)
        p = lmis.get(PER_LEADER)
        if p is not None and p.proof_of is None and p.certified and p.own_threshold is None:
            ctx.progress("the per-leader co-design's own threshold")
            lmis[PER_LEADER] = p.but(own_threshold=own_threshold(ctx, p.chi, p.T_list))
        # a per-leader rung at the common-T point shares that design's chain
        ready = [b for b in CHAIN_BASES if "chain_" + b not in found
                 and (b == "fixed_T" or b in lmis and lmis[b].proof_of != COMMON)]
        # the paper's T's chain ends on the consensus rung (submitted): the others first
        build([b for b in ready if b != "fixed_T"])
        if CONSENSUS_KEY not in lmis:
            lmis[CONSENSUS_KEY] = consensus()
        build([b for b in ready if b == "fixed_T"])
        shared_chain(lmis, found, chains, chain_chi)
    chains = {k: chains[k] for k in ("chain_" + b for b in CHAIN_BASES) if k in chains}
    return lmis, found, chains, chain_chi


def _codesign_thresholds(lmis, chain_chi):
    """``chi.codesign_thresholds``: each co-design's own threshold, its effective gain, how
    it was found and its chain's chi."""
    out = {}
    for k in (COMMON, PER_LEADER):
        own = lmis[k].own_threshold if k in lmis else None
        if own is None or not own.threshold:
            continue
        out[k] = {"threshold": own.threshold,
                  "effective_gain": effective_gain(own.threshold, lmis[k].T_list),
                  "found_by": own.found_by}
        if k in chain_chi:
            out[k]["chain_chi"] = chain_chi[k]
    return out


def _codesign_bounds(lmis):
    """``chi.codesign_bound``: each co-design's proven lower bound on its own optimum and the
    relative gap of its certified chi to it (:mod:`lmi.proofs.dual_bound`)."""
    out = {}
    for k in (COMMON, PER_LEADER):
        r = lmis.get(k)
        if r is None:
            continue
        b = r.dual_bound or DualBound.none(
            "the co-design was not solved in full" + (f": {r.reason}" if r.reason else ""))
        out[k] = b.as_dict(r.chi if r.certified else None)
    return out


def chi_ladder(problem, design, threshold, settings=LadderSettings(), rerun=None,
               progress=lambda _msg: None, executor=None):
    """Every rung of the chi ladder for ``design`` (the paper's observer of Section 5).

    Parameters
    ----------
    problem : ocp.PatternProblem
    design : ocp.observer.ObserverDesign
    threshold : ocp.observer.ThresholdResult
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
    ctx = LadderContext(problem, design, settings, threshold, progress, executor, rerun)
    rungs = closed_form_rungs(ctx)
    early = {}
    lmis, chain_found, chains, chain_chi = _lmi_and_chain_rungs(ctx, early)
    rungs.update(lmis)
    rungs.update(chain_found)
    exact = rungs["exact_threshold"].chi
    ordered = []
    for k in RUNG_KEYS:
        r = rungs[k]
        ratio = r.chi / exact if r.chi is not None and exact else None
        ordered.append(replace(r, ratio_to_exact_threshold=ratio))
    progress("re-running the distributed loop and verifying every certified rung (lmi.proofs.verify)"
             + ("" if executor is None else ", shared with the executor"))
    reruns, proofs = _reruns_and_proofs(ctx, ordered, early)
    return ChiLadder(problem.lambda2, tuple(ordered), _codesign_thresholds(lmis, chain_chi),
                     chains, ctx.codesign_solver, reruns, codesign_bound=_codesign_bounds(lmis),
                     certificate=certificates(ordered, proofs),
                     wall_clock_stopped=tuple(r.key for r in ordered if r.wall_clock))
