"""The ladder's chain rungs: each design certified from 1.01 x its own threshold upward.

A design's chain runs from (1 + :data:`CHAIN_MARGIN`) x its own exact threshold up to a
tail, the lowest chi from which a structured certificate proves every larger chi. Its links
are modal (:mod:`lmi.chains.chain`); where they verify nothing, they are built down from the tail
in the slow-fast split's coordinates (:mod:`lmi.chains.split_chain`), within a budget the chains
share (:class:`SharedBudget`).
"""

from dataclasses import dataclass

import numpy as np

from ocp.observer import effective_gain

from ..proofs.certificate import certified_closed_form_fixed_T
from ..chains.chain import CHAIN_ESCALATE_MAX_DIM, lyapunov_chain
from .consensus_lyapunov import KEY as CONSENSUS_KEY
from .consensus_lyapunov import consensus_lyapunov
from ..rung import RungResult, RungStatus
from ..chains.split_chain import split_chain
from .context import FAILURES
from .rungs import COMMON, PER_LEADER
from .settings import CHAIN_MARGIN

__all__ = ["CHAIN_BASES", "SharedBudget", "chain_rungs", "chain_tail", "shared_chain"]

#: The designs that get a chain: the paper's T and the two co-designs.
CHAIN_BASES = ("fixed_T", COMMON, PER_LEADER)

_CHAIN = "Lyapunov chain"


def _common_T_tail(ctx, T_list, threshold):
    """[(chi, by)]: the consensus Lyapunov matrix's certified chi for a co-design whose T_j
    are one T, as a tail for its chain; tried only up to the size at which the chains
    escalate their proofs (beyond it their links do not verify near the threshold, and the
    search and proof would cost their time for nothing)."""
    if (ctx.size > CHAIN_ESCALATE_MAX_DIM
            or not all(np.array_equal(T, T_list[0]) for T in T_list)):
        return []
    ctx.progress("Lyapunov matrix I (x) Z + 1 1^T (x) Y for the common-T co-design's T")
    try:
        c = consensus_lyapunov(ctx.problem, ctx.design, threshold, T=T_list[0])
    except FAILURES:
        return []
    return [(c.chi, CONSENSUS_KEY)] if c.certified else []


@dataclass(frozen=True)
class Tail:
    """A chain's tail: the lowest certified chi from which a structured certificate proves
    every larger chi, what proved it, and the rung whose chi and certificate it is (None
    where it is not a rung's)."""

    chi: float
    by: str
    rung: str = None


def chain_tail(ctx, base, lmis, consensus):
    """(:class:`Tail`, the design's threshold and its relative rounding band, T_list, why
    there is no tail); ``consensus`` is the paper's T's consensus Lyapunov rung."""
    if base == "fixed_T":
        # the paper's T: the lower of the certified closed form of (14) and the consensus
        # Lyapunov matrix's chi (both prove every chi above them)
        closed = certified_closed_form_fixed_T(ctx.problem, ctx.design)
        tails = [(t.chi, by, key) for t, by, key in ((closed, "closed form of (14)", None),
                                                     (consensus, CONSENSUS_KEY, CONSENSUS_KEY))
                 if t.certified and t.chi]
        thr, band, T_list = (ctx.threshold.threshold, ctx.threshold.rounding_band_relative,
                             None)
        why = f"no certified tail: the closed form of (14) did not pass its check ({closed.reason})"
    else:
        r = lmis[base]
        own, T_list = r.own_threshold, r.T_list
        thr, band = (None, None) if own is None else (own.threshold, own.rounding_band_relative)
        tails = [(r.chi, f"{base} LMI", base)] if r.certified else []
        if base == COMMON and tails and thr:
            tails += [(chi, by, None) for chi, by in _common_T_tail(ctx, T_list, thr)]
        why = f"no certified {base} LMI to end the chain on"
    tail, by, key = min(tails, key=lambda t: t[0]) if tails else (None, None, None)
    return Tail(tail, by, key), thr, band, T_list, why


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


def _split_chain(ctx, base, tail, floor, T_list, budget, modal_why):
    """(ChainResult, reason) of :func:`lmi.chains.split_chain.split_chain` for a design whose modal
    chain verified nothing (``modal_why``), within what is left of ``budget``; (None, why)
    where it proves no link or no budget is left."""
    if budget.left is not None and budget.left <= budget.least:
        budget.clock_stopped = True
        return None, (f"{modal_why}; no chain in the split's coordinates: {budget.left:.0f} s "
                      f"of the user's [lmi] split_chain_seconds were left, below the "
                      f"{budget.least:.0f} s its first link took in an earlier chain")
    ctx.progress(f"Lyapunov chain for {base} in the slow-fast split's coordinates, down from "
                 f"its tail")
    try:
        c = split_chain(ctx.problem, ctx.design, tail, floor, T_list, time_budget=budget.left,
                        max_links=budget.max_links, link_seconds=budget.per_link)
    except FAILURES as exc:
        return None, (f"{modal_why}; in the split's coordinates: numerical failure: "
                      f"{type(exc).__name__}: {exc}")[:400]
    budget.spend(c.seconds, c.checks.get("first_link_seconds"), c.checks.get("link_seconds"))
    budget.clock_stopped = budget.clock_stopped or bool(c.checks.get("wall_clock"))
    if not c.certified:
        return None, f"{modal_why}; in the split's coordinates: {c.reason}"
    return c, f"{c.reason} (the modal chain: {modal_why})"


def _modal_chain(ctx, base, tail, thr_k, band, T_list):
    """(ChainResult or None, reason) of :func:`lmi.chains.chain.lyapunov_chain` from 1.01 x the
    design's threshold ``thr_k``, unless that start lies inside the rounding ``band``."""
    if band is not None and band >= CHAIN_MARGIN:
        # the first link needs W(start) decidably Hurwitz in double: not inside the band
        return None, (
            f"not attempted: its start, {1 + CHAIN_MARGIN:g} x the design's threshold, "
            f"lies inside the band (+-{band:.2g} relative, measured at the threshold) "
            "where double precision does not decide the sign of W(chi)'s spectral "
            "abscissa, so no link can be verified there")
    ctx.progress(f"Lyapunov chain for {base} from {1 + CHAIN_MARGIN:g} x its threshold")
    try:
        c = lyapunov_chain(ctx.problem, ctx.design, thr_k * (1 + CHAIN_MARGIN), tail, T_list,
                           max_links=ctx.settings.chain_links,
                           time_budget=ctx.settings.chain_seconds)
    except FAILURES as exc:
        return None, f"numerical failure: {type(exc).__name__}: {exc}"[:400]
    return c, c.reason


def _links(ctx, base, tail, thr_k, band, T_list, split_budget):
    """(ChainResult or None, reason, whether the user's wall-clock limit stopped either): the
    modal chain from 1.01 x the design's threshold ``thr_k`` up to ``tail``, and where it
    verifies nothing, the split one down from it."""
    split_budget.clock_stopped = False
    if split_budget.modal_hopeless:
        c, why = None, split_budget.modal_hopeless
    else:
        c, why = _modal_chain(ctx, base, tail, thr_k, band, T_list)
        split_budget.clock_stopped = c is not None and bool(c.checks.get("wall_clock"))
        if c is not None and not c.links and ctx.size > CHAIN_ESCALATE_MAX_DIM:
            # the co-designs' first links meet the same dimension and the same limit of
            # precision: they are not tried
            split_budget.modal_hopeless = (
                f"not attempted: at m(n+m) = {ctx.size}, where its ends are decided in "
                f"double-double at most, the modal chain of {base} verified no link")
    if c is None or not c.links:   # the modal chain verified nothing
        split, why = _split_chain(ctx, base, tail, thr_k * (1 + CHAIN_MARGIN), T_list,
                                  split_budget, why)
        c = split or c
    return c, why, split_budget.clock_stopped


def chain_rungs(ctx, lmis, consensus, bases=CHAIN_BASES, split_budget=None):
    """({key: RungResult}, {key: chain record}, {base: chain chi}) of each design of
    ``bases``, certified from 1.01 x its own threshold up to a certified tail
    (``consensus``: the paper's T's consensus Lyapunov rung, a tail for its chain) by modal
    links; where they verify nothing, down from the tail by links in the split's coordinates
    within ``split_budget`` (:class:`SharedBudget`, default ``[lmi] split_chain_seconds``
    and ``split_chain_links``)."""
    settings = ctx.settings
    if split_budget is None:
        split_budget = SharedBudget(settings.split_chain_seconds, settings.split_chain_links)
    rungs, chains, chain_chi = {}, {}, {}
    for base in bases:
        k = "chain_" + base
        if not settings.chain:
            rungs[k] = RungResult.not_run(k, "disabled in [lmi]", solver=_CHAIN)
        elif ctx.size > settings.chain_max_size:
            rungs[k] = RungResult.not_run(k, solver=_CHAIN, reason=(
                f"not attempted: m(n+m) = {ctx.size} exceeds [lmi] chain_max_size = "
                f"{settings.chain_max_size} (each link is an eigen-decomposition of W)"))
        else:
            rungs[k], chain, chi = _chain_of(ctx, base, lmis, consensus, split_budget)
            if chain is not None:
                chains[k], chain_chi[base] = chain, chi
    return rungs, chains, chain_chi


def _chain_of(ctx, base, lmis, consensus, split_budget):
    """(RungResult, chain record or None, chain chi or None) of one design's chain."""
    k = "chain_" + base
    tail, thr_k, band, T_list, why = chain_tail(ctx, base, lmis, consensus)
    if tail.chi is None:
        return RungResult(k, certified=False, reason=why, solver=_CHAIN,
                          status=RungStatus.FAILED), None, None
    if thr_k is None:
        return RungResult(k, certified=False, solver=_CHAIN, status=RungStatus.FAILED, reason=(
            "the design's exact threshold was not found, so there is nowhere to start")), None, None
    clocked = False
    if tail.chi <= thr_k * (1 + CHAIN_MARGIN):
        c, why = None, (f"none needed: its tail is below {1 + CHAIN_MARGIN:g} x the "
                        "design's threshold")
    else:
        c, why, clocked = _links(ctx, base, tail.chi, thr_k, band, T_list, split_budget)
    eff = effective_gain(tail.chi if c is None or c.chi is None else c.chi,
                         T_list or [ctx.design.T] * ctx.problem.m)
    if (c is None or not c.links) and tail.rung is not None:
        # no link below the tail: the tail's own certificate is the design's chain
        ratio = tail.chi / thr_k if thr_k else None     # a threshold of 0: W(0) Hurwitz
        rung = RungResult(k, tail.chi, eff, True, 0.0 if c is None else c.seconds, (
            f"no link below its tail ({why}): the tail alone, {tail.by}, certifies every "
            f"chi above {tail.chi:.6g}"
            + ("" if ratio is None else f", {ratio:.4g} x the design's threshold")),
            solver=_CHAIN, status=RungStatus.OPTIMUM, T_list=T_list, proof_of=tail.rung,
            wall_clock=clocked)
        return rung, {"start": None if c is None else c.start, "tail": tail.chi,
                      "tail_by": tail.by, "intervals": [],
                      **({} if c is None else c.checks), "links": 0,
                      "covered_to": tail.chi, "ratio_to_own_threshold": ratio}, tail.chi
    if c is None:
        return RungResult(k, certified=False, solver=_CHAIN, reason=why,
                          status=RungStatus.FAILED, wall_clock=clocked), None, None
    rung = RungResult(k, c.chi, eff if c.chi is not None else None, c.certified,
                      c.seconds, why, solver=_CHAIN, T_list=T_list, proof=c.proof,
                      status=RungStatus.OPTIMUM if c.certified else RungStatus.FAILED,
                      wall_clock=clocked)
    return rung, {"start": c.start, "tail": c.tail, "tail_by": tail.by,
                  "intervals": [list(lk) for lk in c.links], **c.checks,
                  "ratio_to_own_threshold": c.chi / thr_k if c.chi and thr_k else None}, c.chi


def shared_chain(lmis, rungs, chains, chain_chi):
    """The per-leader co-design's chain where it took the common-T point: the common one's."""
    k, kc = "chain_" + PER_LEADER, "chain_" + COMMON
    p = lmis.get(PER_LEADER)
    if p is None or p.proof_of != COMMON or k in rungs or kc not in rungs:
        return
    r = rungs[kc]
    rungs[k] = RungResult(k, r.chi, r.effective_gain, r.certified, 0.0,
                          f"the common-T co-design's chain (the same design): {r.reason}",
                          solver=r.solver, status=r.status, T_list=r.T_list,
                          proof_of=kc if r.certified else None, wall_clock=r.wall_clock)
    if kc in chains:
        chains[k] = chains[kc]
    if COMMON in chain_chi:
        chain_chi[PER_LEADER] = chain_chi[COMMON]
