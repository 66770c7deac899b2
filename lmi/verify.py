"""Verdicts that are proofs about the floating-point numbers given: definiteness and Lyapunov.

:func:`definite_verdict` decides whether a symmetric matrix (known up to a stated formation
error) is positive definite; :func:`lyapunov_verdict` whether X > 0 and W^T X + X W < 0
for float arrays W, X, the products' rounding included. Each runs the cheapest sound test
first and escalates only when it cannot decide:

1. ``"double"``: the matrix formed in double with an a-priori bound on its rounding
   (Higham, Accuracy and Stability, Sec. 3.5: |fl(A B) - A B| <= gamma_n |A| |B|), then a
   floating-point Cholesky of the shifted matrix fl(A - s I). Where that runs to
   completion, lambda_min(A - s I) >= -beta with beta a multiple of gamma_{n+1} tr(A) (Rump,
   Verification of positive definiteness, BIT 46 (2006) 433-452), so lambda_min(A) is at
   least s - beta - (the shift's own rounding) - (the formation error).
2. ``"double-double"``: the products formed error-free by the splitting of
   :mod:`ocp.multifloat` (three terms), so the formation error is that of rounding the
   exact matrix once to double, u |M|, instead of gamma_n |W|^T |X|: this decides where
   the products cancel. The Cholesky test is as in 1.
3. ``"mpmath-<bits>"``: the same Cholesky test in mpmath at ``bits`` of precision on the
   multi-float matrix (dimension at most :data:`MPMATH_MAX_DIM`): for matrices whose own
   lambda_min is below n u tr(A) in double.

A matrix is proven not definite by a vector v with v^T A v < 0, evaluated in multi-float
with its error bounded. Where no precision decides, the verdict is ``holds = None``.
The error bound of the three-term products is taken as 2^-130 n max|a_i| max|b_j| per
entry, far above the splitting's own 2^-150 (Ozaki, Ogita, Oishi, Rump 2012), so the
constants of that analysis need not be tracked. Gradual underflow is not modelled: the
entries are assumed far above 2^-1000 or zero.
"""

import functools
import time
from dataclasses import dataclass

import numpy as np

from ocp.errors import InputError
from ocp.multifloat import mf_matmul, two_sum

from .newton import cholesky_ok

__all__ = ["Verdict", "definite_verdict", "lyapunov_verdict", "MPMATH_MAX_DIM"]

_U = 2.0 ** -53
#: largest dimension the mpmath stage is tried on (its Cholesky is pure Python, n^3 / 6)
MPMATH_MAX_DIM = 160
MPMATH_BITS = 256
#: the three-term products' error bound, relative to n max|a_i| max|b_j| (see the module)
_MF_REL = 2.0 ** -130


@dataclass(frozen=True)
class Verdict:
    """A proof, a disproof or "undecided", about the float arrays given.

    Attributes
    ----------
    holds : bool or None
        True: proven; False: proven to fail; None: undecided at every precision tried.
    precision : str
        The precision that decided it ("double", "double-double", "mpmath-256"), or the
        highest one tried.
    margin : float
        A proven lower bound on lambda_min of the matrix that must be positive definite
        (> 0 when it holds); when it fails, a proven upper bound on v^T A v / v^T v (< 0).
    level : float
        The bound on every rounding: the products' formation, the shift and the Cholesky.
    seconds : float
    detail : str
    """

    holds: object
    precision: str
    margin: float
    level: float
    seconds: float
    detail: str = ""

    def as_dict(self):
        return {"holds": self.holds, "precision": self.precision, "margin": self.margin,
                "level": self.level, "seconds": self.seconds, "detail": self.detail}


def _gamma(k, u=_U):
    return k * u / (1 - k * u)


def _up(x, k=8):
    """x enlarged past the rounding of the few operations that computed it."""
    return float(x) * (1 + k * _U) + 1e-300


def _rump_beta(diag, n, u=_U):
    """Rump's bound: a completed floating-point Cholesky of a symmetric matrix with this
    diagonal has lambda_min >= -beta (padded by 1.25 for the rounding of beta itself)."""
    g = _gamma(n + 1, u)
    return 1.25 * g / (1 - 2 * g) * float(np.sum(np.abs(diag))) * (1 + 4 * u)


def _cholesky_stage(diag, e, lam_hat, try_shift, u=_U):
    """(margin, level): a proven lower bound on lambda_min of the matrix (formation error e)
    by a shifted Cholesky, or (None, level).

    ``diag`` is the matrix's diagonal, ``try_shift(s)`` returns the diagonal of the computed
    fl(A - s I) when a Cholesky of it runs to completion, else None. ``lam_hat`` estimates
    lambda_min(A); the shift is tried at 9/10 and 1/2 of the way from the rounding level to
    it, then at 1.05 times the level (a larger shift proves a larger margin). The rounding
    of the shift (u |A_ii - s| on the diagonal) and Rump's bound on the shifted matrix are
    subtracted, both enlarged past their own rounding.
    """
    n = diag.size
    dmax = float(np.abs(diag).max()) if n else 0.0
    level = _up(_rump_beta(diag, n, u) + 2 * u * (dmax + abs(lam_hat)) + e)
    if not lam_hat > level:
        return None, level
    for s in (level + 0.9 * (lam_hat - level), level + 0.5 * (lam_hat - level), 1.05 * level):
        d2 = try_shift(s)
        if d2 is None:
            continue
        beta = _rump_beta(d2, n, u)
        shift_err = u * float(np.abs(diag - s).max()) * (1 + 2 * u)
        # the three subtractions round relative to their operands, not to the result
        margin = (s - beta - shift_err - e) - 4 * _U * (s + beta + shift_err + e)
        if margin > 0:
            return float(margin), level
    return None, level


def _double_shift(A):
    n = A.shape[0]

    def try_shift(s):
        As = A - s * np.eye(n)
        return np.diag(As).copy() if cholesky_ok(As) else None
    return try_shift


def _negative_witness(apply, v, err):
    """A proven bound v^T A v / v^T v < 0, from ``apply(v) -> (q, q_err)``, else None."""
    q, q_err = apply(v)
    vv = float(v @ v) * (1 - 4 * _U)
    bound = (q + q_err + err * float(v @ v) * (1 + 4 * _U)) / vv
    return float(bound) if bound < 0 else None


def _mf_sum(parts):
    s = parts[-1]
    for c in reversed(parts[:-1]):
        s = c + s
    return s


def _mf_product(A, B):
    """A @ B in three-term multi-float and the bound on its error (entrywise)."""
    P = mf_matmul(A, B, 3)
    inner = A.shape[1]
    bound = _MF_REL * inner * np.abs(A).max(axis=1, keepdims=True) \
        * np.abs(B).max(axis=0, keepdims=True)
    return P, bound


def _mpmath_stage(parts, e, lam_hat, bits=None):
    """The Cholesky test in mpmath on the exact sum of the float arrays ``parts``.

    The sum is taken exactly (at 4 x 53 + 64 bits more than ``bits``), rounded once to
    ``bits`` (its error added to ``e``), and Cholesky runs at ``bits`` with Rump's bound at
    u = 2^-bits.
    """
    import mpmath
    bits = bits or MPMATH_BITS
    n = parts[0].shape[0]
    u = 2.0 ** -bits
    with mpmath.workprec(bits + 4 * 53 + 64):
        exact = [[mpmath.fsum(mpmath.mpf(float(p[i, j])) for p in parts) for j in range(n)]
                 for i in range(n)]
    with mpmath.workprec(bits):
        M = mpmath.matrix(n, n)
        for i in range(n):
            for j in range(n):
                M[i, j] = +exact[i][j]          # rounded to bits
        absM = np.array([[abs(float(exact[i][j])) for j in range(n)] for i in range(n)])
        e = e + _up(2 * u * np.linalg.norm(absM, "fro"))
        diag = np.array([float(M[i, i]) for i in range(n)])

        def try_shift(s):
            S = M.copy()
            for i in range(n):
                S[i, i] = S[i, i] - mpmath.mpf(s)
            try:       # tol 0: mpmath's default rejects pivots below 2^-bits absolute
                mpmath.cholesky(S, tol=mpmath.mpf(0))
            except (ValueError, ZeroDivisionError):
                return None
            return np.array([float(S[i, i]) for i in range(n)])

        # the diagonals' conversions to float (2^-53 relative) are covered by the 1.25 of
        # Rump's bound and by _up
        return _cholesky_stage(diag, e, lam_hat, try_shift, u)


def definite_verdict(A, formation_error=0.0, *, parts=None, escalate=True):
    """Whether every symmetric A_true with ||A_true - A||_2 <= formation_error is positive
    definite, proven for the float array A.

    Parameters
    ----------
    A : (n, n) array, exactly symmetric
    formation_error : float
        A bound on ||A_true - A||_2 (0: A is the matrix itself).
    parts : list of arrays, optional
        A multi-float whose exact sum is A_true up to ``formation_error`` (then A is its
        rounding, and the mpmath stage works on the sum).
    escalate : bool
        Try mpmath where double precision cannot decide.

    Returns
    -------
    Verdict

    Examples
    --------
    >>> import numpy as np
    >>> v = definite_verdict(np.array([[2.0, 1.0], [1.0, 2.0]]))
    >>> v.holds, v.precision, v.margin > 0.85
    (True, 'double', True)
    """
    t0 = time.perf_counter()
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.array_equal(A, A.T):
        raise InputError("definite_verdict needs an exactly symmetric square matrix")
    if not np.all(np.isfinite(A)):
        return Verdict(None, "double", float("nan"), float("inf"), time.perf_counter() - t0,
                       "the matrix has non-finite entries")
    n = A.shape[0]
    w, V = np.linalg.eigh(A)
    lam = float(w[0])
    margin, level = _cholesky_stage(np.diag(A).copy(), formation_error, lam, _double_shift(A))
    if margin is not None:
        return Verdict(True, "double", margin, level, time.perf_counter() - t0)

    def apply(v):
        return _quadratic_form(A, v)

    if lam < 0:
        neg = _negative_witness(apply, V[:, 0], formation_error)
        if neg is not None:
            return Verdict(False, "double-double", neg, level, time.perf_counter() - t0,
                           "a vector v with v^T A v < 0")
    if escalate and n <= MPMATH_MAX_DIM:
        src = parts if parts is not None else [A]
        m2, l2 = _mpmath_stage(src, formation_error, lam)
        if m2 is not None:
            return Verdict(True, f"mpmath-{MPMATH_BITS}", m2, l2, time.perf_counter() - t0)
        level = l2
    return Verdict(None, f"mpmath-{MPMATH_BITS}" if escalate and n <= MPMATH_MAX_DIM
                   else "double", lam, level, time.perf_counter() - t0,
                   f"lambda_min estimate {lam:.3e} within the rounding level {level:.3e}")


def _quadratic_form(A, v):
    """(v^T A v, a bound on its error), the products in three-term multi-float."""
    n = A.shape[0]
    y, yb = _mf_product(A, v[:, None])
    q = mf_matmul(v[None, :], y, 3)
    ya = np.abs(_mf_sum(list(y)))[:, 0]
    err = float(np.abs(v) @ yb[:, 0]) + _MF_REL * n * float(np.abs(v).max()) * float(ya.max())
    return float(_mf_sum(list(q))[0, 0]), _up(err, n + 8)


def _lyapunov_inputs(W, X, offset):
    """W, X and the offset C as float arrays, checked (InputError names what is wrong)."""
    W = np.asarray(W, dtype=float)
    X = np.asarray(X, dtype=float)
    if W.shape != X.shape or W.ndim != 2 or W.shape[0] != W.shape[1]:
        raise InputError(f"lyapunov_verdict needs square W and X of one size, got {W.shape} "
                         f"and {X.shape}")
    if not np.array_equal(X, X.T):
        raise InputError("lyapunov_verdict needs an exactly symmetric X")
    C = np.zeros_like(X) if offset is None else np.asarray(offset, dtype=float)
    if C.shape != X.shape or not np.array_equal(C, C.T):
        raise InputError("lyapunov_verdict needs an exactly symmetric offset of X's size")
    return W, X, C


def _formed_in_double(W, X, C, w_term):
    """(M, e): M = fl(C - fl(P + P^T)), P = fl(X W), exactly symmetric, and the bound e on
    its distance to C - (X W + W^T X) (gamma_n |X| |W| for the product, u for each sum)."""
    n = W.shape[0]
    P = X @ W
    M = C - (P + P.T)
    S = np.abs(X) @ np.abs(W)
    E = _gamma(n) * (S + S.T) + 2 * _U * (np.abs(M) + np.abs(C))
    return M, _up(np.linalg.norm(E, "fro"), n + 8) + w_term


def _formed_exactly(W, X, C, w_term):
    """(parts, M, e_parts, e): X W formed error-free in triple-double and -(P + P^T) split
    by two_sum, so that sum(parts) is within e_parts of the exact matrix; M is that sum
    rounded to double, within e."""
    n = W.shape[0]
    Pm, Pb = _mf_product(X, W)
    parts = [C]
    for p in Pm:
        parts.extend(two_sum(-p, -p.T))
    M = _mf_sum(parts)        # symmetric: every part is
    e_parts = _up(np.linalg.norm(Pb + Pb.T, "fro"), n + 8) + w_term
    e = e_parts + _up(np.linalg.norm(_gamma(len(parts)) * sum(np.abs(p) for p in parts), "fro"),
                      n + 8)
    return parts, M, e_parts, e


def _lyapunov_form(W, X, C, has_offset, v):
    """(v^T (C - W^T X - X W) v, a bound on its error) in multi-float: v^T C v - 2 z^T y with
    y = W v and z = X v; the errors of y and z, of the multi-float dot product (its own
    splitting bound on the rounded magnitudes, enlarged by u) and of v^T C v."""
    n = W.shape[0]
    y, yb = _mf_product(W, v[:, None])
    z, zb = _mf_product(X, v[:, None])
    q = mf_matmul(tuple(c.T for c in z), y, 3)
    ya, za = np.abs(_mf_sum(list(y)))[:, 0], np.abs(_mf_sum(list(z)))[:, 0]
    ey, ez = yb[:, 0], zb[:, 0]
    err = 2 * (float(za @ ey) + float(ya @ ez) + float(ey @ ez)
               + _MF_REL * n * float(za.max()) * float(ya.max()) * (1 + 4 * _U))
    qc, qc_err = _quadratic_form(C, v) if has_offset else (0.0, 0.0)
    return qc - 2 * float(_mf_sum(list(q))[0, 0]), _up(err, n + 8) + qc_err


def lyapunov_verdict(W, X, offset=None, offset_error=0.0, W_error=None, *, escalate=True):
    """Whether X > 0 and W^T X + X W - offset < 0, proven for the float arrays given.

    The products are formed here, and their rounding is part of the bound: first in
    double, then error-free in multi-float where the double bound is too coarse.

    Parameters
    ----------
    W : (n, n) array
    X : (n, n) array, exactly symmetric
    offset : (n, n) array, exactly symmetric, optional
        A term C of the inequality known apart from W (W^T X + X W - C < 0); for the
        observer, X W(chi) = X W(0) - chi (L_1 (x) I) exactly when X = blkdiag(T_j), so the
        coupling enters as C = 2 chi (L_1 (x) I) without the rounding of any T_j^{-1}.
    offset_error : float
        A bound on ||C_true - C||_2.
    W_error : (n, n) array, optional
        An entrywise bound on |W_true - W| (the rounding that formed W from its data); the
        verdict then holds for every W_true within it.
    escalate : bool
        Try mpmath where double and multi-float formation cannot decide.

    Returns
    -------
    Verdict
        ``holds`` True only when both are proven, False when one is proven to fail;
        ``margin`` and ``level`` are the weaker of the two tests' (absolute, in the units of
        W^T X).

    Examples
    --------
    >>> import numpy as np
    >>> W = np.array([[-1.0, 100.0], [0.0, -1.0]])
    >>> X = np.array([[1.0, 0.0], [0.0, 3000.0]])
    >>> v = lyapunov_verdict(W, X)
    >>> v.holds, bool(np.linalg.eigvalsh(W.T @ X + X @ W).max() < -v.margin)
    (True, True)
    """
    t0 = time.perf_counter()
    W, X, C = _lyapunov_inputs(W, X, offset)
    n = W.shape[0]
    vx = definite_verdict(X, escalate=escalate)
    if vx.holds is not True:
        return Verdict(vx.holds, vx.precision, vx.margin, vx.level, time.perf_counter() - t0,
                       "X > 0: " + (vx.detail or "fails"))
    w_term = float(offset_error)
    if W_error is not None:
        # (W + D)^T X + X (W + D) differs by D^T X + X D: at most 2 || |X| |D| ||_F
        w_term += _up(2 * np.linalg.norm(np.abs(X) @ np.asarray(W_error, dtype=float), "fro"),
                      n + 8)
    M, e1 = _formed_in_double(W, X, C, w_term)
    lam = float(np.linalg.eigvalsh(M)[0])
    margin, level = _cholesky_stage(np.diag(M).copy(), e1, lam, _double_shift(M))
    if margin is not None:
        return Verdict(True, "double", min(margin, vx.margin), max(level, vx.level),
                       time.perf_counter() - t0)
    apply = functools.partial(_lyapunov_form, W, X, C, offset is not None)
    mpmath_ok = escalate and n <= MPMATH_MAX_DIM
    beta = _rump_beta(np.diag(M), n)
    if abs(lam) <= beta and not mpmath_ok:
        # within the Cholesky test's own level in double: a better-formed matrix cannot
        # prove it, the dimension is beyond the mpmath stage, and the sign of the estimate
        # is not to be trusted for a witness either
        return Verdict(None, "double", lam, level, time.perf_counter() - t0,
                       f"lambda_min estimate {lam:.3e} within the Cholesky test's own rounding "
                       f"level {beta:.3e} in double")
    failed = "a vector v on which the Lyapunov inequality is proven to fail"
    if lam < 0:               # a witness from the double matrix costs mat-vec products only
        neg = _negative_witness(apply, np.linalg.eigh(M)[1][:, 0], w_term)
        if neg is not None:
            return Verdict(False, "double-double", neg, level, time.perf_counter() - t0, failed)
    parts, M2, e_mf, e2 = _formed_exactly(W, X, C, w_term)
    lam = float(np.linalg.eigvalsh(M2)[0])   # M2 is within u |M| of the exact matrix
    margin, level2 = _cholesky_stage(np.diag(M2).copy(), e2, lam, _double_shift(M2))
    if margin is not None:
        return Verdict(True, "double-double", min(margin, vx.margin), max(level2, vx.level),
                       time.perf_counter() - t0)
    if lam < 0:
        neg = _negative_witness(apply, np.linalg.eigh(M2)[1][:, 0], w_term)
        if neg is not None:
            return Verdict(False, "double-double", neg, level2, time.perf_counter() - t0, failed)
    if mpmath_ok:
        m3, l3 = _mpmath_stage(parts, e_mf, lam)
        if m3 is not None:
            return Verdict(True, f"mpmath-{MPMATH_BITS}", min(m3, vx.margin), max(l3, vx.level),
                           time.perf_counter() - t0)
        level2 = l3
    return Verdict(None, f"mpmath-{MPMATH_BITS}" if mpmath_ok else "double-double", lam,
                   level2, time.perf_counter() - t0,
                   f"lambda_min estimate {lam:.3e} within the rounding level {level2:.3e}")
