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
(:func:`w_parts`), and what remains (the inverses' own error, below
||T_j^{-1}|| (eps kappa(T_j))^3, and the products' splitting
bound) enters as ``W_error``. Formed in double instead, the inverses' rounding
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
from ocp.multifloat import mf_add, mf_matmul, mf_neg, mf_to_float, two_prod
from ocp.observer import error_matrix
from ocp.rounding import UNIT_ROUNDOFF as U, MULTIFLOAT_REL
from ocp.errors import reraise_input_error

from ..proofs.certificate import unit_lyapunov_solution
from .chain import unit_lyapunov_from_eigen
from ..proofs.split_verdict import split_verdict
from ..proofs.verify import inertia_verdict, lyapunov_verdict

__all__ = ["proven_threshold_bracket", "proven_bracket_end", "bracket_of_ends",
           "coupling_parts", "w_parts", "inverse_dd", "OFFSETS", "BRACKET_MAX_DIM"]

#: Relative distances from the threshold at which each end is tried in the split's
#: coordinates, nearest first.
SPLIT_OFFSETS = (4e-5, 4e-4)
#: Largest m(n+m) at which the split's coordinates are tried: the proof's dense three-term
#: products cost (m(n+m))^3, and above this one try costs more than the section it proves.
SPLIT_MAX_DIM = 2048
#: ... and then with the unit Lyapunov solution.
OFFSETS = (4e-5, 4e-4, 4e-3, 4e-2)
#: Largest m(n+m) at which the bracket is tried (each try is a dense Lyapunov solve).
BRACKET_MAX_DIM = 2048
#: Predicted relative residual of the Lyapunov solution in double above which a try is
#: skipped (:func:`_predicted_residual`).
MAX_PREDICTED_RESIDUAL = 1.0



def inverse_dd(T, steps=2):
    """(R, r): T^{-1} as a three-term multi-float R (fl(T^{-1}) and ``steps`` Newton steps
    R + E R with E = I - R T formed error-free, each squaring the relative error, to about
    (eps kappa(T))^3 after two) and a bound r >= ||T^{-1} - R||_2: with E_2 = I - R T formed
    error-free, T^{-1} - R = E_2 T^{-1}, so ||T^{-1} - R|| <= ||R|| ||E_2|| / (1 - ||E_2||)
    where ||E_2|| < 1; r = inf else."""
    n = T.shape[0]
    R = (np.linalg.inv(T),)
    for _ in range(steps):
        E = mf_to_float(mf_add(np.eye(n), mf_neg(mf_matmul(R, T, 3)), 3))
        R = mf_add(R, mf_matmul(E, R, 3), 3)
    E2 = mf_add(np.eye(n), mf_neg(mf_matmul(R, T, 3)), 3)
    # the three-term product to 2^-130 n max|R| max|T| per entry (lmi.proofs.verify), the rounding
    # of E_2 to double u |E_2|
    e = float(np.linalg.norm(mf_to_float(E2), "fro")) * (1 + 4 * U) \
        + 2.0 ** -130 * n * n * float(np.abs(R[0]).max() * np.abs(T).max())
    if not e < 0.5:
        return R, float("inf")
    Rn = float(np.linalg.norm(R[0], "fro")) * (1 + 4 * U)
    return R, Rn * e / (1 - e) * (1 + 8 * U)


def coupling_parts(problem, design, T_list=None):
    """(W_0, [(R_j, r_j)], L_1): the data of W^(chi) = W_0 - chi blkdiag(T_j^{-1}) (L_1 (x) I)
    with each T_j^{-1} as a double-double R_j within r_j (2-norm) of the exact inverse of the
    float T_j (:func:`inverse_dd`)."""
    m = problem.m
    Ts = [design.T] * m if T_list is None else list(T_list)
    return error_matrix(problem, design, 0.0, T_list), [inverse_dd(T) for T in Ts], design.L1


def w_parts(data, chi):
    """(W, E): W^(chi) of the exact data as a three-term multi-float W and an entrywise bound
    E on its distance to the exact W^(chi) (inverses, products and renormalisation).

    chi L_1 is formed exactly as a double-double (:func:`ocp.multifloat.two_prod`); block row j
    of chi blkdiag(T_j^{-1}) (L_1 (x) I) is R_j (chi L_1[j, :] (x) I), a three-term product.
    """
    W0, inv, L1 = data
    m = L1.shape[0]
    N = W0.shape[0] // m
    cl = two_prod(float(chi), L1)
    rows, bound = [], np.zeros_like(W0)
    eye = np.eye(N)
    for j, (R, r) in enumerate(inv):
        S = tuple(np.kron(c[j][None, :], eye) for c in cl)
        rows.append(mf_matmul(R, S, 3))
        Sa = np.abs(S[0]) + np.abs(S[1])
        bound[j * N:(j + 1) * N] = (r * np.kron(np.abs(cl[0][j])[None, :], np.ones((N, N)))
                                    * (1 + 4 * U)
                                    + 2.0 ** -130 * N * np.abs(R[0]).max(axis=1, keepdims=True)
                                    * Sa.max(axis=0, keepdims=True))
    CM = tuple(np.vstack([r[k] for r in rows]) for k in range(3))
    W = mf_add(W0, mf_neg(CM), 3)
    bound = (bound + MULTIFLOAT_REL * (np.abs(W[0]) + np.abs(CM[0]))) * (1 + 8 * U)
    return W, bound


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
    m = data[2].shape[0]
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
    elif problem.m * problem.N > max_dim:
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
