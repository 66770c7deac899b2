"""The exact stability threshold of W^(chi) as a proven bracket [lo, hi] (eq. 26).

The bisection of :func:`ocp.observer.stability_threshold` reads the sign of a spectral
abscissa computed in double. Here both ends of a bracket around it are proven:

- hi stable: X > 0 with W^T X + X W < 0 (:func:`lmi.verify.lyapunov_verdict`);
- lo unstable: X with W^T X + X W < 0 and v^T X v < 0, so that W has an eigenvalue in the
  open right half-plane (:func:`lmi.verify.inertia_verdict`, Ostrowski-Schneider).

In both X solves W^T X + X W = -I for W = W^(chi) as formed; only the verdict's proof
counts. Each verdict is about the exact W^(chi) = W_0 - chi blkdiag(T_j^{-1}) (L_1 (x) I)
of the design's floats: the rounding of T^{-1}, of the product with L_1 (x) I, of chi M and
of the difference enter as ``W_error`` (:func:`coupling_error`). The bracket is tried at
relative distances :data:`OFFSETS` from the bisected threshold on each side, nearest first.
"""

import time

import numpy as np
import scipy.linalg as sla

from ocp.multifloat import mf_add, mf_matmul, mf_neg, mf_to_float
from ocp.observer import coupling_direction, error_matrix

from .certificate import unit_lyapunov_solution
from .verify import inertia_verdict, lyapunov_verdict

__all__ = ["proven_threshold_bracket", "coupling_error", "OFFSETS", "BRACKET_MAX_DIM"]

#: Relative distances from the bisected threshold at which each end is tried, nearest first.
OFFSETS = (4e-5, 4e-4, 4e-3, 4e-2)
#: Largest m(n+m) at which the bracket is tried: each try is a dense Lyapunov solve and its
#: verdict, up to eight of them, and above this size the rounding of forming W^(chi) from
#: its data, times ||X||, outgrows the margin near the crossing (docs/limitations.md), so the
#: tries would cost several times the threshold search and prove nothing.
BRACKET_MAX_DIM = 256

_U = 2.0 ** -53


def _inverse_error(T):
    """(R, r): R = fl(T^{-1}) and a bound r >= ||T^{-1} - R||_2, from E = I - R T formed
    error-free: ||T^{-1} - R|| <= ||R|| ||E|| / (1 - ||E||) where ||E|| < 1; r = inf else."""
    R = np.linalg.inv(T)
    n = T.shape[0]
    # E = I - R T: the product error-free up to Ozaki's splitting bound (see lmi.verify), the
    # difference taken in multi-float, then rounded once to double (u |E| per entry)
    E = mf_to_float(mf_add(np.eye(n), mf_neg(mf_matmul(R, T, 3)), 3))
    e = float(np.linalg.norm(E, "fro")) * (1 + 4 * _U) \
        + 2.0 ** -130 * n * n * float(np.abs(R).max() * np.abs(T).max())
    if not e < 0.5:
        return R, float("inf")
    return R, float(np.linalg.norm(R, "fro")) * e / (1 - e) * (1 + 8 * _U)


def coupling_error(problem, design, T_list=None):
    """(W_0, M, bound): M = blkdiag(T_j^{-1}) (L_1 (x) I) as :func:`coupling_direction` forms
    it and an entrywise bound on its distance to the exact product with the exact inverses:
    ||T_j^{-1} - fl(T_j^{-1})||_2 |L_1| for the inverses, gamma_n |R| |L_1 (x) I| for the
    product."""
    m, N = problem.m, problem.N
    Ts = [design.T] * m if T_list is None else list(T_list)
    W0 = error_matrix(problem, design, 0.0, T_list)
    M = coupling_direction(problem, design, T_list)
    L1 = np.abs(design.L1)
    inv = [_inverse_error(T) for T in Ts]
    Rabs = sla.block_diag(*[np.abs(R) for R, _ in inv])
    n = m * N
    g = n * _U / (1 - n * _U)
    bound = np.kron(np.diag([r for _, r in inv]) @ L1, np.ones((N, N))) \
        + g * (Rabs @ np.kron(L1, np.eye(N)))
    return W0, M, bound * (1 + 8 * _U)


def _w_at(W0, M, bound, chi):
    """W^(chi) = fl(W_0 - fl(chi M)) and the entrywise bound on its distance to the exact
    W^(chi): chi times M's bound, and one rounding each of chi M and of the difference."""
    cm = chi * M
    W = W0 - cm
    return W, (chi * bound + _U * (np.abs(cm) + np.abs(W))) * (1 + 8 * _U)


def _proof(W0, M, bound, chi, stable):
    """The verdict that W^(chi) is stable (``stable``) or unstable there."""
    W, err = _w_at(W0, M, bound, chi)
    try:
        X = unit_lyapunov_solution(W)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return None, f"no Lyapunov solution at chi = {chi:.8g}: {exc}"
    if not np.all(np.isfinite(X)):
        return None, f"no finite Lyapunov solution at chi = {chi:.8g}"
    v = lyapunov_verdict(W, X, W_error=err) if stable else inertia_verdict(W, X, W_error=err)
    return v, None


def _end(W0, M, bound, thr, sign):
    """The nearest proven end on one side (sign +1: stable above, -1: unstable below):
    (chi, verdict, tried) or (None, last verdict or reason, tried)."""
    last = "not tried"
    tried = []
    for d in OFFSETS:
        chi = thr * (1 + sign * d)
        if chi <= 0:
            break
        v, why = _proof(W0, M, bound, chi, sign > 0)
        tried.append(float(chi))
        if v is not None and v.holds is True:
            return float(chi), v, tried
        last = why or (v.detail or f"not proven ({v.precision})")
    return None, last, tried


def proven_threshold_bracket(problem, design, threshold, T_list=None, max_dim=BRACKET_MAX_DIM):
    """A bracket [lo, hi] around the bisected ``threshold`` with W^(lo) proven unstable and
    W^(hi) proven Hurwitz (see the module).

    Returns
    -------
    dict with ``bracket`` ([lo, hi] or None), ``proven`` (both ends proven),
    ``relative_width`` ((hi - lo) / threshold), ``lo_proof`` and ``hi_proof`` (Verdict
    dicts), ``seconds`` and ``reason`` (why not, where not proven).
    """
    t0 = time.perf_counter()
    size = problem.m * problem.N
    out = {"bracket": None, "proven": False, "relative_width": None, "lo_proof": None,
           "hi_proof": None, "seconds": None, "reason": None}
    if not threshold or threshold <= 0:
        out["reason"] = "no positive threshold to bracket"
    elif size > max_dim:
        out["reason"] = (f"not attempted: m(n+m) = {size} exceeds {max_dim} (each end is a "
                         "dense Lyapunov solve and its proof)")
    else:
        W0, M, bound = coupling_error(problem, design, T_list)
        hi, vh, _ = _end(W0, M, bound, threshold, +1)
        lo, vl, _ = _end(W0, M, bound, threshold, -1)
        out["hi_proof"] = vh.as_dict() if hi is not None else None
        out["lo_proof"] = vl.as_dict() if lo is not None else None
        if hi is not None and lo is not None:
            out.update(bracket=[lo, hi], proven=True, relative_width=(hi - lo) / threshold)
        else:
            out["reason"] = "; ".join(
                f"{side} not proven within {OFFSETS[-1]:g} of the threshold ({why})"
                for side, end, why in (("stable end", hi, vh), ("unstable end", lo, vl))
                if end is None)
    out["seconds"] = time.perf_counter() - t0
    return out
