"""Certify W^(chi) Hurwitz on a whole half-line [chi_0, inf) by a chain of Lyapunov matrices.

The structured LMIs of :mod:`lmi.ladder.chi` and :mod:`lmi.ladder.codesign` certify every chi above
their optimum at once (their matrix is ``base - 2 chi (L_1 (x) I)``, monotone in chi), but
the block structure of V costs a factor over the design's true threshold
(docs/lmi.md). Here the gap between the threshold and such a
certified ``tail`` is closed by finitely many *unstructured* Lyapunov matrices.

For a fixed P > 0 the Lyapunov derivative of eq. (26),

    D_P(chi) = P W^(chi) + W^(chi)^T P = (P W_0 + W_0^T P) - chi (P M + M^T P),

with W^(chi) = W_0 - chi M and M = blkdiag(T_j^{-1}) (L_1 (x) I), is affine in
chi, and the negative definite matrices form a convex set. So if
D_P(a) < 0 and D_P(b) < 0 (proven by :func:`lmi.proofs.verify.lyapunov_verdict`),
W^(chi) is Hurwitz for every chi in [a, b]: one *link*. Links whose intervals
overlap, from ``start`` up to ``tail``, together with the tail's own
certificate prove stability of the design for every chi >= start.

Each link's P is the modal Lyapunov matrix P = Re(V^{-H} V^{-1}) of
W^(c) = V diag(w) V^{-1} at one chi = c (then D_P(c) = V^{-H} diag(2 Re w) V^{-1});
its interval is read off the pencil (D_P(c), P M + M^T P). Near the threshold it reaches
much farther than the solution of W^T P + P W = -I (docs/lmi.md), so it is the only P
tried: where it fails, that one would fail sooner.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.clock import Deadline
from ocp.linalg import eigenvalue_level
from ocp.linalg import symmetric_part as _sym
from ocp.rounding import eigenvalue_rounding_level
from ocp.observer import coupling_direction
from ocp.settings import DEFAULTS

from ..proofs.formation import coupling_parts, w_parts
from ..proofs.verify import lyapunov_verdict

__all__ = ["ChainResult", "lyapunov_chain", "verify_link", "modal_lyapunov_matrix",
           "unit_lyapunov_from_eigen"]

#: Each link's interval is shrunk to this fraction of the exact pencil interval
#: before its two ends are verified, so they are not on the boundary.
SHRINK = DEFAULTS.chain_shrink
#: Largest m(n+m) at which a link's ends escalate beyond double-double (lmi.proofs.verify's
#: congruence and ball-arithmetic stages). Each end's congruence costs two n^3 three-term products:
#: a fraction of a second below this size, seconds at m(n+m) ~ 1300, where a chain across
#: the decades between the 7 x 7 grids' thresholds and their LMI tails, tens of links,
#: could not finish in a run.
CHAIN_ESCALATE_MAX_DIM = 640


@dataclass
class ChainResult:
    """A chain of Lyapunov links certifying W^(chi) Hurwitz on [chi, tail].

    Attributes
    ----------
    chi : float or None
        Lowest chi of the certified union (with the tail's certificate: every
        chi >= this is certified), None if no link was verified.
    certified : bool
        True when the links cover [start, tail] without a gap.
    reason : str
    links : list of (a, c, b, kind)
        Each verified interval [a, b], the chi = c where its P was built and
        the P's kind (``modal``).
    start, tail : float
    seconds : float
    checks : dict
    proof : tuple or None
    """

    chi: object
    certified: bool
    reason: str
    links: list
    start: float
    tail: float
    seconds: float
    checks: dict = field(default_factory=dict)
    #: (Verdict, the Lyapunov matrix's name, what was checked independently) at the lowest
    #: certified chi, where the links prove it themselves (None: proven afterwards, as for
    #: any certified rung)
    proof: object = None


def verify_link(P, data, a, b, verdicts=None):
    """True when P > 0 and D_P(a) < 0 and D_P(b) < 0 are proven (:mod:`lmi.proofs.verify`).

    D_P(chi) = P W(chi) + W(chi)^T P. By convexity this proves W(chi) Hurwitz for every chi
    in [a, b]. The proof is about the exact W(chi) of the design's floats (``data``, a
    :class:`lmi.proofs.formation.CouplingData`): W(chi) is formed error-free up to an
    entrywise bound on W_0's rounding, the inverses' and the products'
    (:func:`lmi.proofs.formation.w_parts`), which the verdict counts. ``verdicts``, a list,
    receives each end's :func:`link_record` where both ends hold.
    """
    P = _sym(P)
    escalate = P.shape[0] <= CHAIN_ESCALATE_MAX_DIM
    ends = []
    for chi in (a, b):
        W, E = w_parts(data, chi)
        v = lyapunov_verdict(W, P, W_error=E, escalate=escalate)
        if v.holds is not True:
            return False
        ends.append(link_record(chi, v))
    if verdicts is not None:
        verdicts.extend(ends)
    return True


def link_record(chi, verdict):
    """What a chain records of one link end's proof: chi, the precision that decided it, its
    margin and level (``chi.chain.*.link_proofs``)."""
    return {"chi": float(chi), "holds": verdict.holds, "precision": verdict.precision,
            "margin": verdict.margin, "level": verdict.level}


def _pencil_interval(P, W, M, c):
    """(a, b) with D_P(chi) < 0 on (a, b) in exact arithmetic, or None if D_P(c) is not < 0.

    ``W`` is W^(c) = W_0 - c M, the loop at the link's centre.
    """
    Dc = _sym(P @ W + W.T @ P)
    H = _sym(P @ M + M.T @ P)
    try:
        L = np.linalg.cholesky(-Dc)
    except np.linalg.LinAlgError:
        return None
    X = sla.solve_triangular(L, H, lower=True)
    G = sla.solve_triangular(L, X.T, lower=True)      # L^{-1} H L^{-T}
    g = np.linalg.eigvalsh(_sym(G))
    # D_P(c + d) = -L (I + d G) L^T
    up = np.inf if g.min() >= 0 else 1.0 / -g.min()
    down = np.inf if g.max() <= 0 else 1.0 / g.max()
    return c - down, c + up


def _inverse(V):
    try:
        return np.linalg.solve(V, np.eye(V.shape[0]))
    except np.linalg.LinAlgError:
        return None


def modal_lyapunov_matrix(V):
    """The modal Lyapunov matrix P = Re(V^{-H} V^{-1}) of W = V diag(w) V^{-1}, or None where
    V is singular: for a Hurwitz W, P W + W^T P = Re(V^{-H} diag(2 Re w) V^{-1}) < 0 in exact
    arithmetic. Only a candidate: its link is proven by :func:`verify_link`."""
    Vi = _inverse(V)
    return None if Vi is None else _sym((Vi.conj().T @ Vi).real)


def unit_lyapunov_from_eigen(V, w):
    """The solution of W^T P + P W = -I from W = V diag(w) V^{-1} at hand:
    P = V^{-H} Z V^{-1} with Z_ij = -(V^H V)_ij / (conj(w_i) + w_j); None where V is singular."""
    Vi = _inverse(V)
    if Vi is None:
        return None
    Z = -(V.conj().T @ V) / (w.conj()[:, None] + w[None, :])
    return _sym((Vi.conj().T @ Z @ Vi).real)


def lyapunov_chain(problem, design, start, tail, T_list=None, max_links=400, time_budget=None):
    """Certify W^(chi) Hurwitz for chi in [start, tail] by overlapping Lyapunov links.

    Parameters
    ----------
    problem, design : the pattern problem and observer design (eq. 26).
    start : float
        Lowest chi to certify (e.g. 1.01 x the exact threshold).
    tail : float
        A chi from which on stability is certified otherwise (a structured LMI,
        monotone in chi); the chain stops once it reaches it.
    T_list : list of ndarray, optional
        The per-leader T_j (default: the paper's T for every leader).
    max_links : int
        The chain's budget of links: when hit, the chain is returned uncertified (``chi``
        None); its verified links still cover [start, checks["covered_to"]].
    time_budget : float, optional
        The user's opt-in wall-clock limit in seconds (None: none), with the same effect;
        ``checks["wall_clock"]`` is True where it stopped the chain.

    Returns
    -------
    ChainResult

    Notes
    -----
    Links are built upward from ``start``; each next centre is placed so that
    its expected downward reach (the previous link's) covers the previous
    link's upper end, and is moved back onto that end if it does not. A link
    is accepted only when :func:`verify_link` passes at both ends.
    """
    t0 = clock.now()
    deadline = Deadline(time_budget)
    data = coupling_parts(problem, design, T_list)
    W0, M = data.W0, coupling_direction(problem, design, T_list)
    links, proofs = [], []
    covered = None            # the links verified so far cover [start, covered]
    c = float(start)
    reason = None
    while True:
        if len(links) >= max_links:
            reason = f"stopped after {max_links} links"
            break
        if deadline.passed():
            reason = f"stopped at the user's time limit of {time_budget:g} s"
            break
        before = covered if covered is not None else float(start)
        # a link ending below this would stop the chain at once (:func:`too_slow`): not
        # worth its proof
        end = _least_useful_end(before, tail, max_links - len(links) - 1)
        link, why = _link(data, W0, M, c, before, end, proofs)
        if link is None and covered is not None and c > covered:
            c = covered   # the guess overshot: build the next link on the covered end itself
            link, why = _link(data, W0, M, c, covered, end, proofs)
        if link is None:
            reason = (f"no Lyapunov link verified at chi = {c:.6g}: {why}"
                      if covered is None else
                      f"no verified link reaches beyond {covered:.6g} ({why})")
            break
        a, b, kind = link
        links.append((a, c, b, kind))
        covered = b
        if covered >= tail:
            break
        spent = clock.now() - t0
        reason, by_clock = too_slow(before, covered, tail, max_links - len(links),
                                     spent / len(links), deadline.left(),
                                     (covered / float(start)) ** (1.0 / len(links))
                                     if start > 0 else None)
        deadline.hit = deadline.hit or by_clock
        if reason:
            break
        c = b + SHRINK * (c - a)   # next centre: its down-reach (~ this one's) should cover b
    ok = covered is not None and covered >= tail and reason is None
    # the first link reaches below start, every link's lower end is >= 0
    chi = min(lk[0] for lk in links) if ok else None
    checks = {"links": len(links), "covered_to": covered,
              "kinds": {"modal": len(links)}, "wall_clock": deadline.hit, "link_proofs": proofs}
    return ChainResult(chi, ok, reason or f"{len(links)} verified links cover [{start:.6g}, {tail:.6g}]",
                       links, float(start), float(tail), clock.now() - t0, checks)


#: A chain stops early once, at the factor by which its last link advanced, the tail is more
#: than this many times the links left away: links reach farther as chi moves away from the
#: threshold, so the count is an overestimate, but not by orders of magnitude.
CREEP_FACTOR = 10.0
#: The same for the user's opt-in time limit: the first links, nearest the threshold, are the
#: narrowest, so the projection from them overestimates several times.
TIME_CREEP_FACTOR = 3.0



def links_to(ratio, growth):
    """How many links, each advancing the covered end by the factor ``growth``, cover the
    factor ``ratio`` that is left (inf where they do not advance)."""
    return float(np.log(ratio) / np.log(growth)) if growth > 1.0 else np.inf


def too_slow(before, covered, tail, links_left, seconds_per_link=None, time_left=None,
              mean_growth=None, downward=False):
    """(why the chain stops early or None, whether the user's time limit is why): at the factor
    by which its last link advanced the covered end, reaching the tail would take
    :data:`CREEP_FACTOR` times more links than are left, or (with the user's time limit
    ``time_left``) more than :data:`TIME_CREEP_FACTOR` times the time left at the links'
    mean advance (``mean_growth``) and mean cost so far. ``downward``: a chain built down
    from its tail (:mod:`lmi.chains.split_chain`), whose covered end falls toward ``tail``, its
    floor."""
    num, den = (before, covered) if downward else (covered, before)
    growth = num / den if den > 0 else np.inf
    ratio = covered / tail if downward else tail / covered
    target = "floor" if downward else "tail"
    needed = links_to(ratio, growth)
    away = (f"stopped after its link to {covered:.6g}: it advanced the covered end by a "
            f"relative {growth - 1:.2e}, at which the {target} {tail:.6g} is {needed:.3g} links "
            "away")
    if needed > CREEP_FACTOR * links_left:
        return f"{away}, more than {CREEP_FACTOR:g} x the {links_left} left", False
    if time_left is None:
        return None, False
    # the time projection at the links' mean advance: one narrow link is no trend
    mean = mean_growth if mean_growth is not None else growth
    ahead = links_to(ratio, mean)
    if ahead * seconds_per_link > TIME_CREEP_FACTOR * time_left:
        return (f"stopped after its link to {covered:.6g}: at the links' mean relative "
                f"advance {mean - 1:.2e} the {target} {tail:.6g} is {ahead:.3g} links away, at "
                f"{seconds_per_link:.2g} s per link more than {TIME_CREEP_FACTOR:g} x the "
                f"{max(time_left, 0.0):.0f} s left of the user's time limit"), True
    return None, False


def _least_useful_end(before, tail, links_left):
    """The least upper end b of a link from ``before`` that :func:`too_slow`'s link count
    accepts: b^(K + 1) = before^K tail with K = CREEP_FACTOR x links_left (or the tail)."""
    if not before > 0:
        return None
    k = CREEP_FACTOR * links_left
    # a hair below, so that no link the rule accepts is turned away by the rounding of exp
    return min(float(tail), float(np.exp((np.log(tail) + k * np.log(before)) / (k + 1)))) * (
        1 - 1e-12)


def _link(data, W0, M, c, must_cover, least_end=None, proofs=None):
    """One verified link (a, b, kind) built at chi = c with a <= must_cover and, when given,
    b >= least_end, or (None, why). ``W0`` and ``M`` as formed in double build the
    candidate; ``data`` is what :func:`verify_link` proves it about, and ``proofs`` receives
    its ends' proofs."""
    W = W0 - c * M
    w, V = np.linalg.eig(W)
    i = int(np.argmax(w.real))
    a_ = float(w[i].real)
    if a_ >= 0:
        return None, f"W(chi) is not Hurwitz there (spectral abscissa {a_:.2e})"
    level = eigenvalue_rounding_level(W)
    if abs(a_) <= level:   # norm-wise undecided: that eigenvalue's own level (as the oracle)
        level = eigenvalue_level(W, w[i])
        if abs(a_) <= level:
            return None, (f"W(chi) is not decidably Hurwitz there (spectral abscissa {a_:.2e}, "
                          f"rounding level of that eigenvalue {level:.1e})")
    P = modal_lyapunov_matrix(V)
    if P is None:
        return None, "the eigenvector matrix of W(chi) is singular: no modal P"
    iv = _pencil_interval(P, W, M, c)
    if iv is None:
        return None, "modal P: P W + W^T P not negative definite at the centre"
    lo, hi = iv
    a = max(c - SHRINK * (c - lo), 0.0) if np.isfinite(lo) else 0.0
    b = c + SHRINK * (hi - c) if np.isfinite(hi) else None
    if b is None:   # D_P decreasing for ever: verify a finite upper end far out instead
        b = c + 1e3 * max(c, 1.0)
    if a > must_cover:
        return None, f"modal P: its interval starts at {a:.6g}, above {must_cover:.6g}"
    if least_end is not None and b < least_end:
        return None, (f"modal P: its interval [{a:.6g}, {b:.6g}] ends below {least_end:.6g}, "
                      "too near to advance the chain")
    if verify_link(P, data, a, b, proofs):
        return (a, b, "modal"), None
    return None, f"modal P: its ends [{a:.6g}, {b:.6g}] are not proven by lmi.proofs.verify"
