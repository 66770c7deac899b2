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
3. ``"double-double congruence"``: for a matrix whose own lambda_min is below the Cholesky
   test's level in double (n u tr(A)), the congruence B = Z A Z^T with Z = Lambda^{-1/2} Q^T
   from the eigendecomposition of A's rounding, formed error-free from A's multi-float
   parts (its error bounded entrywise), then the Cholesky test of 1 on B ~ I. B > 0 proves
   A > 0 for any Z (B > 0 makes Z nonsingular), so Z is only a preconditioner; the margin
   in A's units is lambda_min(B) / ||Z||_2^2. Dimension at most
   :data:`CONGRUENCE_MAX_DIM` (two products of n^3, about 30 BLAS products each).
4. ``"mpmath-<bits>"``: the same Cholesky test in mpmath at ``bits`` of precision on the
   multi-float matrix (dimension at most :data:`MPMATH_MAX_DIM`): for matrices whose
   eigendecomposition in double is no preconditioner (lambda_min of the rounding <= 0).

Every Cholesky test runs on D A D with D a diagonal of powers of two that brings A's
diagonal into [1, 4): exact, and lambda_min(A) >= lambda_min(D A D) / max d_i^2, while
Rump's level drops from gamma tr(A) to gamma tr(D A D) (van der Sluis: the diagonal
scaling is within a factor n of the best one). A Lyapunov inequality can also be tested
in a ``basis`` S = S_m (x) I_N with S_m unit lower triangular and integer: S^T M S > 0 if
and only if M > 0, and for the observer S_m = [1, e_2, ..., e_m] puts the consensus
subspace, where the coupling chi (L_1 (x) I) vanishes exactly, into a block of its own, so
that the scaling separates the O(1) consensus block from the O(chi) rest.

A matrix is proven not definite by a vector v with v^T A v < 0, evaluated in multi-float
with its error bounded. Where no precision decides, the verdict is ``holds = None``.
The error bound of the three-term products is taken as 2^-130 n max|a_i| max|b_j| per
entry, far above the splitting's own 2^-150 (Ozaki, Ogita, Oishi, Rump 2012), so the
constants of that analysis need not be tracked. Gradual underflow is not modelled: the
entries are assumed far above 2^-1000 or zero.
"""

import functools
from dataclasses import dataclass

import numpy as np

from ocp import clock
from ocp.errors import InputError
from ocp.multifloat import mf_matmul, mf_to_float, multifloat, two_sum
from ocp.rounding import UNIT_ROUNDOFF as U, MULTIFLOAT_REL, gamma, round_up

from ..interior.newton import cholesky_ok

__all__ = ["Verdict", "definite_verdict", "lyapunov_verdict", "inertia_verdict", "norm2_bound",
           "error_bound", "MPMATH_MAX_DIM", "CONGRUENCE_MAX_DIM"]

#: largest dimension the mpmath stage is tried on (its Cholesky is pure Python, n^3 / 6)
MPMATH_MAX_DIM = 160
MPMATH_BITS = 256
#: largest dimension the congruence stage is tried on (two three-term products of n^3)
CONGRUENCE_MAX_DIM = 2048
CONGRUENCE = "double-double congruence"
#: the stages, cheapest first
_PRECISIONS = ("double", "double-double", CONGRUENCE, f"mpmath-{MPMATH_BITS}")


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


def _higher(a, b):
    """The higher of two stages' precisions (a verdict is as strong as its weakest proof, and
    needed the precision of its hardest)."""
    return max(a, b, key=_PRECISIONS.index)


def _rump_beta(diag, n, u=U):
    """Rump's bound: a completed floating-point Cholesky of a symmetric matrix with this
    diagonal has lambda_min >= -beta (padded by 1.25 for the rounding of beta itself)."""
    g = gamma(n + 1, u)
    return 1.25 * g / (1 - 2 * g) * float(np.sum(np.abs(diag))) * (1 + 4 * u)


def _cholesky_stage(diag, e, lam_hat, try_shift, u=U):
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
    level = round_up(_rump_beta(diag, n, u) + 2 * u * (dmax + abs(lam_hat)) + e)
    if not lam_hat > level:
        return None, level
    for s in (level + 0.9 * (lam_hat - level), level + 0.5 * (lam_hat - level), 1.05 * level):
        d2 = try_shift(s)
        if d2 is None:
            continue
        beta = _rump_beta(d2, n, u)
        shift_err = u * float(np.abs(diag - s).max()) * (1 + 2 * u)
        # the three subtractions round relative to their operands, not to the result
        margin = (s - beta - shift_err - e) - 4 * U * (s + beta + shift_err + e)
        if margin > 0:
            return float(margin), level
    return None, level


def _scaling(diag):
    """Powers of two d_i with d_i^2 diag_i in [1, 4) (1 where diag_i <= 0), so that D A D is
    formed exactly."""
    d = np.ones_like(diag)
    pos = np.isfinite(diag) & (diag > 0)
    d[pos] = np.ldexp(1.0, -(np.floor(np.log2(diag[pos])).astype(int) // 2))
    return d


@dataclass(frozen=True)
class _Scaled:
    """The Cholesky test of :func:`_cholesky_stage` on B = D A D; ``margin`` (None when it
    does not prove A > 0) and ``level`` in A's units, ``lam`` and ``beta`` (Rump's level of
    the Cholesky itself) in B's."""

    margin: object
    level: float
    lam: float
    beta: float
    B: np.ndarray
    d: np.ndarray
    dmax2: float

    def witness(self):
        """x = D v for v B's eigenvector of its least eigenvalue: x^T A x = v^T B v."""
        return np.linalg.eigh(self.B)[1][:, 0] * self.d

    def in_A(self, x):
        return x / self.dmax2     # exact: dmax2 is a power of two


def _scaled_stage(A, E=None, e=0.0):
    """The Cholesky test on A (exactly symmetric floats) within ``E`` (entrywise) plus ``e``
    (a 2-norm bound) of the true matrix, run on D A D (see the module)."""
    n = A.shape[0]
    d = _scaling(np.diag(A).copy())
    dd = np.outer(d, d)
    B = A * dd
    dmax2 = float(d.max()) ** 2
    eB = dmax2 * float(e)
    if E is not None:
        eB += round_up(np.linalg.norm(E * dd, "fro"), n + 8)
    lam = float(np.linalg.eigvalsh(B)[0]) if n else 0.0
    margin, level = _cholesky_stage(np.diag(B).copy(), eB, lam, _double_shift(B))
    return _Scaled(None if margin is None else margin / dmax2, level / dmax2, lam,
                   _rump_beta(np.diag(B), n), B, d, dmax2)


def _double_shift(A):
    n = A.shape[0]

    def try_shift(s):
        As = A - s * np.eye(n)
        return np.diag(As).copy() if cholesky_ok(As) else None
    return try_shift


def _negative_witness(apply, v, err):
    """A proven bound v^T A v / v^T v < 0, from ``apply(v) -> (q, q_err)``, else None."""
    q, q_err = apply(v)
    vv = float(v @ v) * (1 - 4 * U)
    bound = (q + q_err + err * float(v @ v) * (1 + 4 * U)) / vv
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
    bound = MULTIFLOAT_REL * inner * np.abs(A).max(axis=1, keepdims=True) \
        * np.abs(B).max(axis=0, keepdims=True)
    return P, bound


def norm2_bound(Z):
    """An upper bound on ||Z||_2: sqrt(||Z||_1 ||Z||_inf), rounded up."""
    a = np.abs(Z)
    return round_up(np.sqrt(float(a.sum(axis=0).max()) * float(a.sum(axis=1).max())), Z.shape[0] + 8)


def _congruence_stage(parts, E=None, e=0.0):
    """(margin, level) of the congruence test (module, stage 3) on the symmetric matrix
    A_true within ``E`` (entrywise, or None) plus ``e`` (2-norm) of the exact sum of the
    float arrays ``parts``, in A's units; margin None when it does not prove A_true > 0.

    A's sum is renormalised to three terms (the truncation, below 2^-130 |A| per entry,
    is added to E) and scaled to D A D by the powers of two of :func:`_scaling` (exact; a
    matrix whose diagonal spans many orders has its small eigenvalues resolved by the
    eigendecomposition of D A D's rounding, not of A's, and lambda_min(A) >=
    lambda_min(D A D) / max d_i^2), Z = Lambda^{-1/2} Q^T from the eigendecomposition of
    its rounding, and B = Z D A D Z^T formed by two three-term products with their bounds
    carried through |Z| (|Z| E |Z|^T for A's own error, ||Z||_2^2 e for the 2-norm term);
    B's symmetric part is rounded once to double and tested by the Cholesky test of stage 1.
    """
    A3 = multifloat(tuple(parts), 3)
    d = _scaling(np.diag(mf_to_float(A3)).copy())
    dd = np.outer(d, d)
    dmax2 = float(d.max()) ** 2
    A3 = tuple(p * dd for p in A3)          # exact: powers of two
    E = None if E is None else E * dd
    e = e * dmax2
    m, level = _congruence_scaled(A3, E, e)
    return (None if m is None else m / dmax2), level / dmax2


def _congruence_scaled(A3, E, e):
    """:func:`_congruence_stage` on the three-term A3, already scaled."""
    n = A3[0].shape[0]
    Af = mf_to_float(A3)
    Ab = np.abs(A3[0]) * 2.0 ** -130 + (0.0 if E is None else E)
    lam, Q = np.linalg.eigh((Af + Af.T) / 2)
    if not lam[0] > 0:       # the rounding is not definite: no preconditioner from it
        return None, float("inf")
    Z = (Q / np.sqrt(lam)).T
    Za = np.abs(Z)
    zn2 = norm2_bound(Z) ** 2 * (1 + 4 * U)
    ZA = mf_matmul(Z, A3, 3)
    b1 = (MULTIFLOAT_REL * n * Za.max(axis=1, keepdims=True) * np.abs(A3[0]).max(axis=0, keepdims=True)
          * 1.01 + Za @ Ab) * (1 + (n + 8) * U)
    B3 = mf_matmul(ZA, Z.T, 3)
    b2 = (MULTIFLOAT_REL * n * np.abs(ZA[0]).max(axis=1, keepdims=True) * Za.max(axis=1)[None, :]
          * 1.01 + b1 @ Za.T) * (1 + (n + 8) * U)
    Bs = mf_to_float(B3)
    B = (Bs + Bs.T) * 0.5     # exact halving; the sum rounds once (u |B| below)
    EB = ((b2 + b2.T) * 0.5 + 2 * U * (np.abs(B) + np.abs(Bs))) * (1 + 8 * U)
    st = _scaled_stage(B, EB, zn2 * e)
    # lambda_min(A) >= lambda_min(B) / ||Z||_2^2 (x = Z^T y: x^T A x = ... >= lam_B |y|^2)
    return (None if st.margin is None else st.margin / zn2 * (1 - 4 * U)), st.level / zn2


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
        e = e + round_up(2 * u * np.linalg.norm(absM, "fro"))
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
        # Rump's bound and by round_up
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
    t0 = clock.now()
    A = np.asarray(A, dtype=float)
    if A.ndim != 2 or A.shape[0] != A.shape[1] or not np.array_equal(A, A.T):
        raise InputError("definite_verdict needs an exactly symmetric square matrix")
    if A.shape[0] == 0:
        raise InputError("definite_verdict needs a non-empty matrix")
    formation_error = error_bound(formation_error, "formation_error")
    if not np.all(np.isfinite(A)):
        return Verdict(None, "double", float("nan"), float("inf"), clock.now() - t0,
                       "the matrix has non-finite entries")
    n = A.shape[0]
    st = _scaled_stage(A, e=formation_error)
    if st.margin is not None:
        return Verdict(True, "double", st.margin, st.level, clock.now() - t0)
    if st.lam < 0:
        neg = _negative_witness(functools.partial(_quadratic_form, A), st.witness(),
                                formation_error)
        if neg is not None:
            return Verdict(False, "double-double", neg, st.level, clock.now() - t0,
                           "a vector v with v^T A v < 0")
    level = st.level
    if escalate and n <= CONGRUENCE_MAX_DIM and st.lam > -2 * st.level * st.dmax2:
        m2, l2 = _congruence_stage(parts if parts is not None else [A], e=formation_error)
        if m2 is not None:
            return Verdict(True, CONGRUENCE, m2, l2, clock.now() - t0)
    if escalate and n <= MPMATH_MAX_DIM:
        dd = np.outer(st.d, st.d)
        src = [p * dd for p in (parts if parts is not None else [A])]
        m2, l2 = _mpmath_stage(src, st.dmax2 * formation_error, st.lam)
        if m2 is not None:
            return Verdict(True, f"mpmath-{MPMATH_BITS}", st.in_A(m2), st.in_A(l2),
                           clock.now() - t0)
        level = st.in_A(l2)
    return Verdict(None, f"mpmath-{MPMATH_BITS}" if escalate and n <= MPMATH_MAX_DIM
                   else "double", st.in_A(st.lam), level, clock.now() - t0,
                   f"lambda_min estimate {st.in_A(st.lam):.3e} within the rounding level "
                   f"{level:.3e}")


def _quadratic_form(A, v):
    """(v^T A v, a bound on its error), the products in three-term multi-float."""
    n = A.shape[0]
    y, yb = _mf_product(A, v[:, None])
    q = mf_matmul(v[None, :], y, 3)
    ya = np.abs(_mf_sum(list(y)))[:, 0]
    err = float(np.abs(v) @ yb[:, 0]) + MULTIFLOAT_REL * n * float(np.abs(v).max()) * float(ya.max())
    return float(_mf_sum(list(q))[0, 0]), round_up(err, n + 8)


def error_bound(value, name, shape=None):
    """``value`` as a float (or, with ``shape``, an array of that shape or a float): a bound,
    so every entry is a non-negative number (inf allowed: nothing is then proven). A negative
    or NaN bound would enlarge the margin it is meant to shrink.

    Raises
    ------
    InputError
        An entry is negative or NaN, or an array's shape is not ``shape``.

    >>> error_bound(0.5, "offset_error")
    0.5
    """
    b = np.asarray(value, dtype=float)
    if b.ndim and (shape is None or b.shape != shape):
        raise InputError(f"{name} needs a number" + ("" if shape is None else
                         f" or an array of shape {shape}") + f", got shape {b.shape}")
    if np.any(np.isnan(b)) or np.any(b < 0):
        raise InputError(f"{name} is a bound: every entry must be a non-negative number")
    return float(b) if b.ndim == 0 else b


def _offset_error(offset_error, shape):
    """(entrywise bound or None, 2-norm bound) from a scalar or an array ``offset_error``."""
    oe = error_bound(offset_error, "offset_error", shape)
    if np.ndim(oe) == 0:
        return None, oe
    return oe, 0.0


def _as_parts(A):
    return tuple(np.asarray(p, dtype=float) for p in (A if isinstance(A, (tuple, list)) else (A,)))


def _lyapunov_inputs(W, X, offset, basis):
    """W and X as tuples of parts (exact sums), the offset C and the basis factor S_m as
    float arrays, checked (InputError names what is wrong)."""
    Wp, Xp = _as_parts(W), _as_parts(X)
    W = Wp[0]
    # W's further parts that are zero (a multi-float short of its terms) cost products only
    Wp = (W,) + tuple(p for p in Wp[1:] if np.any(p))
    if (not Xp or any(p.shape != W.shape for p in Xp + Wp) or W.ndim != 2
            or W.shape[0] != W.shape[1]):
        raise InputError(f"lyapunov_verdict needs square W and X of one size, got "
                         f"{[p.shape for p in Wp]} and {[p.shape for p in Xp]}")
    if W.shape[0] == 0:
        raise InputError("lyapunov_verdict needs a non-empty W and X")
    if not all(np.array_equal(p, p.T) for p in Xp):
        raise InputError("lyapunov_verdict needs an exactly symmetric X (every part of it)")
    C = np.zeros_like(W) if offset is None else np.asarray(offset, dtype=float)
    if C.shape != W.shape or not np.array_equal(C, C.T):
        raise InputError("lyapunov_verdict needs an exactly symmetric offset of X's size")
    if basis is None:
        return Wp, Xp, C, None
    Sm = np.asarray(basis, dtype=float)
    m = Sm.shape[0] if Sm.ndim == 2 else 0
    if (Sm.ndim != 2 or Sm.shape != (m, m) or m == 0 or W.shape[0] % m
            or not np.array_equal(Sm, np.round(Sm)) or np.any(np.triu(Sm, 1))
            or np.any(np.diag(Sm) != 1)):
        raise InputError(f"lyapunov_verdict needs basis as an integer, unit lower-triangular "
                         f"(m, m) array with m dividing {W.shape[0]} (so S = S_m (x) I is "
                         f"nonsingular), got shape {Sm.shape}")
    return Wp, Xp, C, Sm


def _formed_in_double(W, X, C):
    """(M, E): M = fl(C - fl(P + P^T)), P = fl(X W), exactly symmetric, and the entrywise
    bound E on its distance to C - (X W + W^T X) (gamma_n |X| |W| for the product, u for
    each sum)."""
    n = W.shape[0]
    P = X @ W
    M = C - (P + P.T)
    S = np.abs(X) @ np.abs(W)
    return M, (gamma(n) * (S + S.T) + 2 * U * (np.abs(M) + np.abs(C))) * (1 + 8 * U)


def _block_rows(X, N):
    """X's diagonal blocks when X is block diagonal with N x N blocks, else None."""
    n = X.shape[0]
    if N is None or N == n:
        return None
    m = n // N
    blocks = [X[j * N:(j + 1) * N, j * N:(j + 1) * N] for j in range(m)]
    rest = X.copy()
    for j in range(m):
        rest[j * N:(j + 1) * N, j * N:(j + 1) * N] = 0.0
    return None if np.any(rest) else blocks


def _repeated_block(X, N):
    """Y when every N x N block of X is the same Y (X = 1 1^T (x) Y), else None."""
    n = X.shape[0]
    if N is None or N == n:
        return None
    Y = X[:N, :N]
    m = n // N
    return Y if np.array_equal(X, np.tile(Y, (m, m))) else None


def _repeated_product(Y, W):
    """(1 1^T (x) Y) W in three-term multi-float and its entrywise bound: every block row is
    Y S with S the sum of W's block rows, taken exactly to three terms (its truncation below
    2^-130 sum_k |W_k|), so the product costs m^2 times fewer operations than the dense one."""
    N = Y.shape[0]
    m = W.shape[0] // N
    rows = tuple(W[k * N:(k + 1) * N] for k in range(m))
    S = multifloat(rows, 3, renormalise=True)
    P = mf_matmul(Y, S, 3)
    Sa = np.abs(S[0])
    trunc = 2.0 ** -130 * sum(np.abs(r) for r in rows)
    b = (MULTIFLOAT_REL * N * np.abs(Y).max(axis=1, keepdims=True) * Sa.max(axis=0, keepdims=True)
         * 1.01 + np.abs(Y) @ trunc) * (1 + (N + 8) * U)
    return tuple(np.tile(p, (m, 1)) for p in P), np.tile(b, (m, 1))


def _mf_xw(Xp, Wp, N=None):
    """X W in multi-float (three terms per part of X) and its entrywise error bound: block
    row by block row for a part that is block diagonal with N x N blocks (m times fewer
    operations), from the sum of W's block rows for a part 1 1^T (x) Y. W's further parts
    (below u |W| in a normalised multi-float) are multiplied in double, with
    gamma_n |X| |W_k| as their bound."""
    W = Wp[0]
    comps, bound = [], 0.0
    for X in Xp:
        for Wk in Wp[1:]:
            comps.append(X @ Wk)
            bound = bound + gamma(W.shape[0]) * (np.abs(X) @ np.abs(Wk)) * (1 + 8 * U)
        blocks = _block_rows(X, N)
        Y = None if blocks is not None else _repeated_block(X, N)
        if Y is not None:
            P, b = _repeated_product(Y, W)
        elif blocks is None:
            P, b = _mf_product(X, W)
        else:
            rows = [_mf_product(T, W[j * N:(j + 1) * N]) for j, T in enumerate(blocks)]
            P = tuple(np.vstack([r[0][k] for r in rows]) for k in range(3))
            b = np.vstack([r[1] for r in rows])
        comps.extend(P)
        bound = bound + b
    return tuple(comps), bound


def _formed_exactly(W, Xp, C, E_C=None, basis=None):
    """(parts, M, E_parts, E): the exact matrix C - (X W + W^T X), or in the basis
    S = S_m (x) I the matrix C - S^T (X W + W^T X) S (C then given in that basis), as
    multi-float parts whose sum is within E_parts (entrywise) of it; M is that sum rounded
    to double, within E."""
    n = W[0].shape[0]
    N = None if basis is None else n // basis.shape[0]
    Pm, Pb = _mf_xw(Xp, W, N)
    if basis is not None:
        Pm, Pb = _congruence(basis, Pm, Pb)
    parts = [C]
    for p in Pm:
        parts.extend(two_sum(-p, -p.T))
    M = _mf_sum(parts)        # symmetric: every part is
    E_parts = (Pb + Pb.T) * (1 + 8 * U) + (0.0 if E_C is None else E_C)
    E = E_parts + gamma(len(parts)) * sum(np.abs(p) for p in parts) * (1 + 8 * U)
    return parts, M, E_parts, E


def left_kron(Sm, parts, bound):
    """(S_m^T (x) I) applied to a multi-float of n x n arrays, error-free up to the returned
    entrywise bound (the input's bound carried through |S_m|^T). Block rows whose row of
    S_m^T is a unit vector are copied; only the others are products."""
    m, n = Sm.shape[0], parts[0].shape[0]
    N = n // m
    St = Sm.T
    mixed = [r for r in range(m) if np.count_nonzero(St[r]) != 1 or St[r, r] != 1]
    flat = tuple(p.reshape(m, N * n) for p in parts)
    out = [p.copy() for p in flat]
    err = bound.reshape(m, N * n).copy()
    if mixed:
        prod = mf_matmul(St[mixed], flat, 3)
        mag = sum(np.abs(p) for p in flat)
        rows = np.abs(St[mixed])
        e = (MULTIFLOAT_REL * m * rows.max(axis=1, keepdims=True) * mag.max(axis=0, keepdims=True)
             + rows @ bound.reshape(m, N * n)) * (1 + (m + 8) * U)
        out.extend(np.zeros_like(out[0]) for _ in range(len(prod) - len(out)))
        for k, p in enumerate(out):
            p[mixed] = prod[k] if k < len(prod) else 0.0
        err[mixed] = e
    return tuple(p.reshape(n, n) for p in out), err.reshape(n, n)


def _congruence(Sm, parts, bound):
    """S^T P S for S = S_m (x) I, P a multi-float with an entrywise error bound."""
    left, lb = left_kron(Sm, parts, bound)
    right, rb = left_kron(Sm, tuple(p.T for p in left), lb.T)
    return tuple(p.T for p in right), rb.T


def _lyapunov_form(W, X, C, has_offset, v):
    """(v^T (C - W^T X - X W) v, a bound on its error) in multi-float: v^T C v - 2 z^T y with
    y = W v and z = X v; the errors of y and z, of the multi-float dot product (its own
    splitting bound on the rounded magnitudes, enlarged by u) and of v^T C v."""
    n = W[0].shape[0]
    y, yb = _mf_product(W[0], v[:, None])
    for Wk in W[1:]:      # below u |W| each: the sum of the three-term product and W_k v
        y2, yb2 = _mf_product(Wk, v[:, None])
        y = multifloat(y + y2, 3)
        yb = yb + yb2 + 2.0 ** -150 * np.abs(y[0])
    z, zb = _mf_product(X, v[:, None])
    q = mf_matmul(tuple(c.T for c in z), y, 3)
    ya, za = np.abs(_mf_sum(list(y)))[:, 0], np.abs(_mf_sum(list(z)))[:, 0]
    ey, ez = yb[:, 0], zb[:, 0]
    err = 2 * (float(za @ ey) + float(ya @ ez) + float(ey @ ez)
               + MULTIFLOAT_REL * n * float(za.max()) * float(ya.max()) * (1 + 4 * U))
    qc, qc_err = _quadratic_form(C, v) if has_offset else (0.0, 0.0)
    return qc - 2 * float(_mf_sum(list(q))[0, 0]), round_up(err, n + 8) + qc_err


def _x_definite(Xp, basis, escalate):
    """X > 0: block by block where X is one block-diagonal part in the basis's blocks; for a
    sum of parts, on its rounding with that rounding as the formation error."""
    if len(Xp) > 1:
        Xf = functools.reduce(np.add, Xp)
        e = round_up(np.linalg.norm(gamma(len(Xp)) * sum(np.abs(p) for p in Xp), "fro"))
        return definite_verdict(Xf, formation_error=e, escalate=escalate)
    X = Xp[0]
    blocks = None if basis is None else _block_rows(X, X.shape[0] // basis.shape[0])
    if blocks is None:
        return definite_verdict(X, escalate=escalate)
    vs = [definite_verdict(T, escalate=escalate) for T in blocks]
    worst = min(vs, key=lambda v: (v.holds is True, v.holds is None, v.margin))
    if worst.holds is not True:
        return worst
    return Verdict(True, max((v.precision for v in vs), key=_PRECISIONS.index),
                   min(v.margin for v in vs), max(v.level for v in vs),
                   sum(v.seconds for v in vs))


def _w_bound(Xp, W_error, n):
    """An entrywise bound on |D^T X + X D| over every |D| <= W_error: |X| W_error and its
    transpose (|X| = the sum of the parts' magnitudes), enlarged past the rounding of these
    sums of non-negative floats (each below the exact one by at most gamma_n relative, and
    by the underflow of its terms), or None without W_error. Entrywise rather than as a
    2-norm, so that the diagonal scaling of the Cholesky stages weighs it entry by entry:
    a 2-norm bound is scaled by the largest weight of all."""
    if W_error is None:
        return None
    absx = sum(np.abs(p) for p in Xp)
    F = absx @ np.asarray(W_error, dtype=float)
    return (F + F.T) * (1 + 2 * (n + len(Xp) + 8) * U) + 1e-300


def _add_bounds(*bounds):
    """The sum of the entrywise bounds given (None for none), enlarged past its rounding."""
    given = [b for b in bounds if b is not None]
    if not given:
        return None
    return given[0] if len(given) == 1 else sum(given) * (1 + 4 * len(given) * U)


def lyapunov_verdict(W, X, offset=None, offset_error=0.0, W_error=None, *, basis=None,
                     escalate=True, extended=True, x_verdict=None):
    """Whether X > 0 and W^T X + X W - offset < 0, proven for the float arrays given.

    The products are formed here, and their rounding is part of the bound: first in
    double, then error-free in multi-float where the double bound is too coarse.

    Parameters
    ----------
    W : (n, n) array, or a tuple of them
        A tuple is the exact sum of its parts, e.g. a double-double (hi, lo) formed
        error-free from W's data; the parts after the first are multiplied in double.
    X : (n, n) array, exactly symmetric, or a tuple of them
        A tuple is the exact sum of its parts (e.g. blkdiag(T_j) + 1 1^T (x) Y, whose sum
        would round); then, as with a ``basis``, only True or None is returned.
    offset : (n, n) array, exactly symmetric, optional
        A term C of the inequality known apart from W (W^T X + X W - C < 0); for the
        observer, X W(chi) = X W(0) - chi (L_1 (x) I) exactly when X = blkdiag(T_j), so the
        coupling enters as C = 2 chi (L_1 (x) I) without the rounding of any T_j^{-1}.
        With a ``basis``, C is given in it: S^T C S.
    offset_error : float or (n, n) array
        A bound on ||C_true - C||_2, or an entrywise bound on |C_true - C|.
    W_error : (n, n) array, optional
        An entrywise bound on |W_true - W| (the rounding that formed W from its data); the
        verdict then holds for every W_true within it. Not with a ``basis``.
    basis : (m, m) array, optional
        An integer unit lower-triangular S_m: the inequality is tested as
        S^T (C - W^T X - X W) S > 0 with S = S_m (x) I_{n/m} (nonsingular, so equivalently),
        formed error-free. Only True or None is returned then.
    escalate : bool
        Try mpmath where double and multi-float formation cannot decide.
    extended : bool
        Form the products in multi-float where the double stage does not prove the
        inequality (for X a float array without a basis); with False such a verdict is
        undecided ("double"): for a caller with a cheaper second candidate.
    x_verdict : Verdict, optional
        :func:`definite_verdict` of this same X (a float array, no basis), for a caller that
        tests one X against several W: X > 0 is then not decided again.

    Returns
    -------
    Verdict
        ``holds`` True only when both are proven, False when one is proven to fail;
        ``margin`` and ``level`` are the weaker of the two tests' (absolute, in the units of
        W^T X; with a basis, of S^T W^T X S).

    Raises
    ------
    InputError
        Shapes, symmetry or the basis not as described.

    Examples
    --------
    >>> import numpy as np
    >>> W = np.array([[-1.0, 100.0], [0.0, -1.0]])
    >>> X = np.array([[1.0, 0.0], [0.0, 3000.0]])
    >>> v = lyapunov_verdict(W, X)
    >>> v.holds, bool(np.linalg.eigvalsh(W.T @ X + X @ W).max() < -v.margin)
    (True, True)
    """
    t0 = clock.now()
    W, Xp, C, Sm = _lyapunov_inputs(W, X, offset, basis)
    if W_error is not None:
        W_error = error_bound(W_error, "W_error", W[0].shape)
    if Sm is not None and W_error is not None:
        raise InputError("lyapunov_verdict takes W_error or a basis, not both")
    reuse = x_verdict is not None and Sm is None and len(Xp) == 1
    vx = x_verdict if reuse else _x_definite(Xp, Sm, escalate)
    if vx.holds is not True:
        return Verdict(vx.holds, vx.precision, vx.margin, vx.level, clock.now() - t0,
                       "X > 0: " + (vx.detail or "fails"))
    return _inequality_verdict(W, Xp, C, offset_error, W_error, Sm, escalate, t0, vx,
                               extended)


def inertia_verdict(W, X, W_error=None, *, escalate=True):
    """Whether W has an eigenvalue in the open right half-plane, proven for the float arrays
    given: W^T X + X W < 0 and a vector v with v^T X v < 0 (Ostrowski and Schneider, Some
    theorems on the inertia of general matrices, J. Math. Anal. Appl. 4 (1962) 72-84: then W
    has as many eigenvalues with positive real part as X has negative eigenvalues).

    Parameters as :func:`lyapunov_verdict` (X one exactly symmetric array, no offset, no
    basis). Returns a Verdict whose ``holds`` is True (proven unstable) or None; ``margin``
    and ``level`` are the inequality's, and ``detail`` gives v^T X v / v^T v.

    Examples
    --------
    >>> import numpy as np
    >>> W = np.array([[0.5, 1.0], [0.0, -1.0]])
    >>> X = np.array([[-1.0, 0.0], [0.0, 1.0]])       # W^T X + X W = [[-1, -1], [-1, -2]]
    >>> inertia_verdict(W, X).holds
    True
    """
    t0 = clock.now()
    W, Xp, C, _ = _lyapunov_inputs(W, X, None, None)
    if W_error is not None:
        W_error = error_bound(W_error, "W_error", W[0].shape)
    none = Verdict(True, "double", float("inf"), 0.0, 0.0)
    v = _inequality_verdict(W, Xp, C, 0.0, W_error, None, escalate, t0, none)
    if v.holds is not True:
        return Verdict(None, v.precision, v.margin, v.level, clock.now() - t0,
                       "W^T X + X W < 0 not proven" + (f": {v.detail}" if v.detail else ""))
    w, V = np.linalg.eigh(Xp[0])
    neg = _negative_witness(functools.partial(_quadratic_form, Xp[0]), V[:, 0], 0.0)
    if neg is None:
        return Verdict(None, v.precision, v.margin, v.level, clock.now() - t0,
                       f"no vector with v^T X v < 0 proven (least eigenvalue {w[0]:.3e})")
    return Verdict(True, v.precision, v.margin, v.level, clock.now() - t0,
                   f"v^T X v / v^T v <= {neg:.3e} with W^T X + X W < 0")


def _inequality_verdict(Wp, Xp, C, offset_error, W_error, Sm, escalate, t0, vx,
                        extended=True):
    """The verdict on C - (W^T X + X W) > 0 for W the exact sum of the parts ``Wp``, its
    margins combined with ``vx`` (X's own)."""
    n = C.shape[0]
    E_C, w_term = _offset_error(offset_error, C.shape)
    # W's own error joins the offset's: without a basis C is in W's coordinates
    E_C = _add_bounds(E_C, _w_bound(Xp, W_error, n))
    if Sm is None and len(Xp) == 1:
        X = Xp[0]
        M, E = _formed_in_double(Wp[0], X, C)
        # in double, W's further parts enter as a perturbation of its leading part
        rest = sum(np.abs(p) for p in Wp[1:]) * (1 + len(Wp) * U) if len(Wp) > 1 else None
        st = _scaled_stage(M, _add_bounds(E, E_C, _w_bound(Xp, rest, n)), w_term)
        if st.margin is not None:
            return Verdict(True, _higher("double", vx.precision), min(st.margin, vx.margin),
                           max(st.level, vx.level), clock.now() - t0)
        early = _decided_in_double(Wp, X, C, st, _witness_term(w_term, E_C), escalate, t0)
        if early is not None:
            return early
        if not extended:
            return Verdict(None, "double", st.in_A(st.lam), st.level, clock.now() - t0,
                           "not proven in double; multi-float formation not asked for")
    return _lyapunov_extended(Wp, Xp, C, E_C, w_term, Sm, vx, escalate, t0)


def _witness_term(w_term, E_C):
    """The 2-norm bound a witness's quadratic form carries: the scalar terms and ||E_C||_F."""
    return w_term + (0.0 if E_C is None else round_up(np.linalg.norm(E_C, "fro")))


def _decided_in_double(W, X, C, st, w_term, escalate, t0):
    """The verdict when the double stage settles it without a proof of the inequality:
    undecidable at the Cholesky's own level, or a witness that it fails; else None."""
    n = C.shape[0]
    if abs(st.lam) <= st.beta and not (escalate and n <= CONGRUENCE_MAX_DIM):
        # within the Cholesky test's own level in double: a better-formed matrix cannot
        # prove it, the dimension is beyond the congruence and mpmath stages (or they are
        # not asked for), and the sign of the estimate is not to be trusted for a witness
        return Verdict(None, "double", st.in_A(st.lam), st.level, clock.now() - t0,
                       f"lambda_min estimate {st.in_A(st.lam):.3e} within the Cholesky test's "
                       f"own rounding level {st.in_A(st.beta):.3e} in double")
    if st.lam < 0:            # a witness from the double matrix costs mat-vec products only
        return _witness_verdict(W, X, C, st, w_term, t0)
    return None


def _witness_verdict(W, X, C, st, w_term, t0):
    """False, with the witness st.witness() of the double matrix, where its quadratic form
    in multi-float is proven negative; else None."""
    neg = _negative_witness(functools.partial(_lyapunov_form, W, X, C, bool(np.any(C))),
                            st.witness(), w_term)
    if neg is None:
        return None
    return Verdict(False, "double-double", neg, st.level, clock.now() - t0,
                   "a vector v on which the Lyapunov inequality is proven to fail")


def _lyapunov_extended(W, Xp, C, E_C, w_term, Sm, vx, escalate, t0):
    """The multi-float formation's stage, then the congruence and (small n) mpmath stages."""
    n = C.shape[0]
    parts, M2, E_mf, E2 = _formed_exactly(W, Xp, C, E_C, Sm)
    st = _scaled_stage(M2, E2, w_term)      # M2 is within u |M| of the exact matrix
    if st.margin is not None:
        return Verdict(True, _higher("double-double", vx.precision), min(st.margin, vx.margin),
                       max(st.level, vx.level), clock.now() - t0)
    if Sm is None and len(Xp) == 1 and st.lam < 0:
        failed = _witness_verdict(W, Xp[0], C, st, _witness_term(w_term, E_C), t0)
        if failed is not None:
            return failed
    level = st.level
    # a lambda_min estimate below minus twice the level fails by more than every rounding
    # the level bounds: a higher precision cannot make the inequality hold
    hopeless = st.lam < -2 * st.level * st.dmax2
    if escalate and n <= CONGRUENCE_MAX_DIM and not hopeless:
        m2, l2 = _congruence_stage(parts, E_mf, w_term)
        if m2 is not None:
            return Verdict(True, _higher(CONGRUENCE, vx.precision), min(m2, vx.margin),
                           max(l2, vx.level), clock.now() - t0)
    mpmath_ok = escalate and n <= MPMATH_MAX_DIM and not hopeless
    if mpmath_ok:
        dd = np.outer(st.d, st.d)
        e = st.dmax2 * w_term + round_up(np.linalg.norm(E_mf * dd, "fro"), n + 8)
        m3, l3 = _mpmath_stage([p * dd for p in parts], e, st.lam)
        if m3 is not None:
            return Verdict(True, _higher(f"mpmath-{MPMATH_BITS}", vx.precision),
                           min(st.in_A(m3), vx.margin),
                           max(st.in_A(l3), vx.level), clock.now() - t0)
        level = st.in_A(l3)
    where = ("below minus twice the rounding level" if hopeless else
             "within the rounding level")
    return Verdict(None, f"mpmath-{MPMATH_BITS}" if mpmath_ok else "double-double",
                   st.in_A(st.lam), level, clock.now() - t0,
                   f"lambda_min estimate {st.in_A(st.lam):.3e} {where} {level:.3e}")
