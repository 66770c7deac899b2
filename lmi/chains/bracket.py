"""The exact stability threshold of W^(chi) as a proven bracket [lo, hi] (eq. 26).

The bisection of :func:`ocp.observer.stability_threshold` reads the sign of a spectral
abscissa computed in double. Here both ends of a bracket around it are proven:

- hi stable: X > 0 with W^T X + X W < 0 (:func:`lmi.proofs.verify.lyapunov_verdict`);
- lo unstable: X with W^T X + X W < 0 and v^T X v < 0, so that W has an eigenvalue in the
  open right half-plane (:func:`lmi.proofs.verify.inertia_verdict`, Ostrowski-Schneider).

Each end is first tried in the coordinates of the slow-fast split of W^(chi)
(:func:`lmi.proofs.split_verdict.split_verdict`, a matrix similar to W^(chi) formed error-free up to
a bound, and a Lyapunov matrix built from its slow subsystem) at :data:`SPLIT_OFFSETS`. Where
that proves no end, X solves W^T X + X W = -I for W = W^(chi) rounded to double, at
:data:`OFFSETS`. Only the verdict's proof counts. Each verdict is about the exact
W^(chi) = W_0 - chi blkdiag(T_j^{-1}) (L_1 (x) I) of the design's floats: W^(chi) is passed
to it as a three-term multi-float formed error-free from T_j^{-1} in triple-double
(:func:`lmi.proofs.formation.w_parts`), and what remains (W_0's rounding, the inverses' own
error, below ||T_j^{-1}|| (eps kappa(T_j))^3, and the products' splitting bound) enters as
``W_error``. Formed in double instead, the inverses' rounding
(eps kappa(T_j) ||T_j^{-1}||) times chi ||X|| outgrows the margin near the crossing on the
7 x 7 grids. The bracket is tried at relative distances :data:`OFFSETS` from the bisected
threshold on each side, nearest first: the offsets are the end's budget, the same on every
machine. Offsets at which the unit Lyapunov solution in double is predicted too inaccurate to be
proven (from W's eigendecomposition, farthest offset first) are not tried, and a try whose
residual in double is already indefinite is not passed to the verdict.
"""


import numpy as np

from ocp import clock
from ocp.linalg import norm_2
from ocp.errors import reraise_input_error

from ..proofs.certificate import certified_closed_form_fixed_T, unit_lyapunov_solution
from ..proofs.definite import CONGRUENCE_MAX_DIM
from ..proofs.formation import coupling_parts, w_parts
from .chain import lyapunov_chain, unit_lyapunov_from_eigen
from .split_chain import split_chain
from ..proofs.split_verdict import split_verdict
from ..proofs.verify import inertia_verdict, lyapunov_verdict

__all__ = ["proven_threshold_bracket", "proven_bracket_end", "bracket_attempted",
           "bracket_of_ends", "OFFSETS",
           "BRACKET_MAX_DIM", "UNIT_LYAPUNOV_MAX_DIM", "stable_above", "RAY_LINKS"]

#: Relative distances from the threshold at which each end is tried in the split's
#: coordinates, nearest first.
SPLIT_OFFSETS = (4e-5, 4e-4)
#: Largest m(n+m) at which the split's coordinates are tried: the proof's dense three-term
#: products cost (m(n+m))^3, and above this one try costs more than the section it proves.
SPLIT_MAX_DIM = 4096
#: ... and then with the unit Lyapunov solution.
OFFSETS = (4e-5, 4e-4, 4e-3, 4e-2)
#: Largest m(n+m) at which the unit Lyapunov solution is tried, and the ray above hi
#: proven: their verdicts are decided at the full order, whose escalation stops at
#: :data:`lmi.proofs.definite.CONGRUENCE_MAX_DIM`, and above it they cost minutes per try
#: without deciding.
UNIT_LYAPUNOV_MAX_DIM = CONGRUENCE_MAX_DIM
#: Largest m(n+m) at which the bracket is tried (each try is a dense Lyapunov solve).
BRACKET_MAX_DIM = SPLIT_MAX_DIM
#: Predicted relative residual of the Lyapunov solution in double above which a try is
#: skipped (:func:`_predicted_residual`).
MAX_PREDICTED_RESIDUAL = 1.0



def _predicted_residual(W):
    """eps ||W||_2 ||X||_2 for X of W^T X + X W = -I built from W's eigendecomposition
    (:func:`lmi.chains.chain.unit_lyapunov_from_eigen`, a few times cheaper than the Schur solve):
    the order of the relative residual the unit Lyapunov solution in double will have, and
    whether W looks Hurwitz at all; an estimate that skips hopeless tries, no proof."""
    w, V = np.linalg.eig(W)
    Xe = unit_lyapunov_from_eigen(V, w)
    if Xe is None:
        return float("inf"), float(w.real.max())
    return 2.0 ** -52 * norm_2(W) * norm_2(Xe), float(w.real.max())


def _proof(data, chi, stable, formed=None):
    """(verdict, why) that W^(chi) is stable (``stable``) or unstable there; verdict None
    with the reason where no proof was tried. ``formed``: :func:`w_parts` at chi, if at hand."""
    W, err = formed or w_parts(data, chi)
    Wf = W[0]
    try:
        X = unit_lyapunov_solution(Wf)
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        return None, f"no Lyapunov solution at chi = {chi:.8g}: {exc}"
    if not np.all(np.isfinite(X)):
        return None, f"no finite Lyapunov solution at chi = {chi:.8g}"
    R = X @ Wf
    lam = float(np.linalg.eigvalsh(-(R + R.T)).min())
    if not lam > 0:     # the residual in double already fails: the proof could not hold
        return None, (f"not proven at chi = {chi:.8g}: -(W^T X + X W) in double has "
                      f"lambda_min {lam:.2e} (the Schur solve's residual)")
    v = (lyapunov_verdict(W, X, W_error=err) if stable
         else inertia_verdict(W, X, W_error=err))
    return v, None


def _first_offset(data, thr, sign):
    """(index into OFFSETS of the nearest offset worth a try, or None; why; its
    :func:`w_parts`). The residual is predicted at the farthest offset first: hopeless there,
    it is hopeless nearer the crossing too (the abscissa shrinks, ||X|| grows); else from the
    nearest offset outward, the first prediction that passes."""
    def hopeless(i):
        chi = thr * (1 + sign * OFFSETS[i])
        if chi <= 0:
            return f"chi = {chi:.8g} is not positive", None
        formed = w_parts(data, chi)
        rho, absc = _predicted_residual(formed[0][0])
        if rho < MAX_PREDICTED_RESIDUAL:
            return None, formed
        return (f"not tried at chi = {chi:.8g}: the Lyapunov solution in double would have "
                f"a relative residual of order {rho:.1e} (abscissa {absc:.2e})"), None

    far = len(OFFSETS) - 1
    why, far_formed = hopeless(far)
    if why is not None:
        return None, why + ", and nearer the crossing more", None
    for i in range(far):
        why_i, formed = hopeless(i)
        if why_i is None:
            return i, why, formed
        why = why_i
    return far, why, far_formed


def _split_end(data, N, thr, sign):
    """The nearest end proven by :func:`lmi.proofs.split_verdict.split_verdict` at
    :data:`SPLIT_OFFSETS`: (chi, verdict) or (None, why)."""
    m = data.L1.shape[0]
    why = ("not tried (a single leader)" if m < 2 else
           f"not tried at m(n+m) = {m * N} > {SPLIT_MAX_DIM}" if m * N > SPLIT_MAX_DIM else None)
    for off in SPLIT_OFFSETS if why is None else ():
        chi = thr * (1 + sign * off)
        W, err = w_parts(data, chi)
        v, fail = split_verdict(W, err, N, sign > 0)
        if v is not None and v.holds is True:
            return float(chi), v
        why = f"split coordinates at chi = {chi:.8g}: " + (fail or v.detail or "not proven")
    return None, why


def _end(data, N, thr, sign):
    """The nearest proven end on one side (sign +1: stable above, -1: unstable below):
    (chi, verdict, tried) or (None, last verdict or reason, tried): first in the split's
    coordinates, then with the unit Lyapunov solution at offsets from :func:`_first_offset`
    on."""
    chi, v = _split_end(data, N, thr, sign)
    if chi is not None:
        return chi, v, [chi]
    split_why = f"{v}; " if v else ""
    size = data.L1.shape[0] * N
    if size > UNIT_LYAPUNOV_MAX_DIM:
        return None, split_why + (f"the unit Lyapunov solution not tried at m(n+m) = {size} "
                                  f"> {UNIT_LYAPUNOV_MAX_DIM}"), []
    first, last, formed = _first_offset(data, thr, sign)
    tried = []
    if first is None:
        return None, split_why + (last or "no positive chi to try"), tried
    last = split_why + (last or "not tried")
    for i in range(first, len(OFFSETS)):
        chi = thr * (1 + sign * OFFSETS[i])
        if chi <= 0:
            break
        v, why = _proof(data, chi, sign > 0, formed if i == first else None)
        tried.append(float(chi))
        if v is not None and v.holds is True:
            return float(chi), v, tried
        last = split_why + (why or (v.detail or f"not proven ({v.precision})"))
    return None, last, tried


def bracket_attempted(problem, max_dim=BRACKET_MAX_DIM):
    """Whether :func:`proven_bracket_end` tries an end for ``problem``: m(n+m) at most
    ``max_dim``."""
    return problem.m * problem.N <= max_dim


def proven_bracket_end(problem, design, threshold, side, T_list=None,
                       max_dim=BRACKET_MAX_DIM):
    """One end of :func:`proven_threshold_bracket`, on its own (so that the two can run in
    two places): ``side`` +1 is the stable end above the threshold, -1 the unstable end
    below. It tries :data:`SPLIT_OFFSETS`, then :data:`OFFSETS`, nearest first, until one
    is proven.

    Returns
    -------
    dict with ``chi`` (the proven end, or None), ``proof`` (its Verdict dict, or None),
    ``why`` (where not proven), ``tried`` (False where the end was not attempted) and
    ``seconds``.
    """
    t0 = clock.now()
    out = {"chi": None, "proof": None, "why": None, "tried": False}
    if not threshold or threshold <= 0:
        out["why"] = "no positive threshold to bracket"
    elif not bracket_attempted(problem, max_dim):
        out["why"] = (f"not attempted: m(n+m) = {problem.m * problem.N} exceeds {max_dim} "
                      "(each end is a dense Lyapunov solve and its proof)")
    else:
        out["tried"] = True
        data = coupling_parts(problem, design, T_list)
        chi, v, _ = _end(data, problem.N, threshold, side)
        if chi is None:
            out["why"] = v
        else:
            out.update(chi=chi, proof=v.as_dict())
    out["seconds"] = clock.now() - t0
    return out


def bracket_of_ends(threshold, hi, lo):
    """The record of :func:`proven_threshold_bracket` from its two ends
    (:func:`proven_bracket_end` with side +1 and -1), wherever each ran; ``seconds`` is the
    sum of theirs."""
    out = {"bracket": None, "proven": False, "relative_width": None,
           "lo_proof": lo["proof"], "hi_proof": hi["proof"],
           "seconds": hi["seconds"] + lo["seconds"], "reason": None}
    if hi["chi"] is not None and lo["chi"] is not None:
        out.update(bracket=[lo["chi"], hi["chi"]], proven=True,
                   relative_width=(hi["chi"] - lo["chi"]) / threshold)
    elif not hi["tried"]:
        out["reason"] = hi["why"]          # neither end was tried, for the same reason
    else:
        out["reason"] = "; ".join(
            f"{name} not proven within {OFFSETS[-1]:g} of the threshold ({end['why']})"
            for name, end in (("stable end", hi), ("unstable end", lo)) if end["chi"] is None)
    return out


#: Most links of the chain that carries a proven upper end up to a certified tail: modal
#: links up from hi, then links in the slow-fast split's coordinates down to it.
RAY_LINKS = 64
RAY_SPLIT_LINKS = 16


def stable_above(problem, design, hi, above=None, max_links=RAY_LINKS):
    """Whether W^(chi) is proven Hurwitz for every chi >= ``hi`` (the paper's T), and by what.

    ``above`` is (chi_a, by): a certificate of every chi >= chi_a that is at hand (the chi
    ladder's chain for the paper's T, its links and tail), or None. Where chi_a <= hi it
    covers the ray. Otherwise a Lyapunov chain (:func:`lmi.chains.chain.lyapunov_chain`, its
    links proven on the exact W^(chi)) is built from hi up to chi_a, or, without one, up to
    the certified closed form of (14), which covers every chi above it. Where its first
    link cannot be built (hi lies in the band where double precision does not decide the
    sign of W's abscissa), links in the slow-fast split's coordinates are built down from
    chi_a to hi (:func:`lmi.chains.split_chain.split_chain`). Those chains are built only
    up to m(n+m) = :data:`UNIT_LYAPUNOV_MAX_DIM`.

    Returns
    -------
    dict with ``holds`` (True or False), ``by`` (what proves it, or None), ``links`` (those
    built here), ``seconds`` and ``reason`` (where it does not hold).
    """
    t0 = clock.now()
    out = {"holds": False, "by": None, "links": 0, "reason": None}
    size = problem.m * problem.N
    if above is not None and above[0] is not None and above[0] <= hi:
        out.update(holds=True, by=f"{above[1]}: every chi >= {above[0]:.8g}")
    elif size > UNIT_LYAPUNOV_MAX_DIM:
        out["reason"] = (f"no certificate at hand covers hi, and chains up to one are not "
                         f"built at m(n+m) = {size} > {UNIT_LYAPUNOV_MAX_DIM}")
    else:
        if above is None or above[0] is None:
            tail = certified_closed_form_fixed_T(problem, design)
            above = (tail.chi, "the certified closed form of (14)") if tail.certified else None
        if above is None:
            out["reason"] = "no certificate of a ray above hi to reach: the closed form of (14) failed"
        else:
            out.update(_chain_to(problem, design, hi, above, max_links))
    out["seconds"] = clock.now() - t0
    return out


def _chain_to(problem, design, hi, above, max_links):
    """{holds, by, links, reason} of the chains of :func:`stable_above` from hi to
    ``above``'s chi: modal links upward, else links in the split's coordinates downward."""
    top, by = above
    c = lyapunov_chain(problem, design, hi, top, max_links=max_links)
    if c.certified:
        k = len(c.links)
        return {"holds": True, "links": k, "by": (f"{k} proven Lyapunov link{'' if k == 1 else 's'}"
                                                  f" from hi to {top:.8g}, then {by}")}
    why = f"no proven modal chain from hi up to {top:.8g}: {c.reason}"
    if problem.m < 2:
        return {"links": len(c.links), "reason": why}
    s = split_chain(problem, design, top, hi, max_links=RAY_SPLIT_LINKS)
    k = len(s.links)
    if s.chi is not None and s.chi <= hi:
        return {"holds": True, "links": k, "by": (
            f"{k} proven link{'' if k == 1 else 's'} in the slow-fast split's coordinates from "
            f"{top:.8g} down to {s.chi:.8g} <= hi, then {by}")}
    return {"links": k, "reason": f"{why}; in the split's coordinates: {s.reason}"}


def proven_threshold_bracket(problem, design, threshold, T_list=None, max_dim=BRACKET_MAX_DIM):
    """A bracket [lo, hi] around the bisected ``threshold`` with W^(lo) proven unstable and
    W^(hi) proven Hurwitz (see the module): its two ends (:func:`proven_bracket_end`), one
    after the other.

    Returns
    -------
    dict with ``bracket`` ([lo, hi] or None), ``proven`` (both ends proven),
    ``relative_width`` ((hi - lo) / threshold), ``lo_proof`` and ``hi_proof`` (Verdict
    dicts), ``seconds`` and ``reason`` (why not, where not proven).
    """
    hi, lo = (proven_bracket_end(problem, design, threshold, side, T_list, max_dim)
              for side in (+1, -1))
    return bracket_of_ends(threshold, hi, lo)
