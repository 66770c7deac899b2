"""Definiteness verdicts that are proofs about the floating-point numbers given.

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
4. ``"arb-<bits>"``: a Cholesky factorisation of the shifted multi-float matrix in ball
   arithmetic (python-flint's arb, :data:`BALL_BITS`), every pivot proven positive
   (dimension at most :data:`BALL_MAX_DIM`): for matrices whose eigendecomposition in
   double is no preconditioner (lambda_min of the rounding <= 0). The balls enclose every
   rounding, so no a-priori bound is needed; a pivot whose ball contains zero escalates to
   the next precision.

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
constants of that analysis need not be tracked.

Underflow and overflow: a matrix whose largest entry lies outside [2^-400, 2^400] is first
scaled by a power of two into [1, 2) (:func:`ocp.rounding.power_of_two_scaling`), exactly
where no entry falls below the normal range, and with that rounding added to the formation
error where one does; the verdict is then carried back (:func:`unscaled`). In that range
the error-free products hold, and every error bound carries
:data:`ocp.rounding.UNDERFLOW_BOUND` per entry for what gradual underflow adds to the
smallest products. Rump's bound carries its own underflow term. A margin that falls to the
underflow level proves nothing.
"""

import functools
import threading
from dataclasses import dataclass

import numpy as np

from ocp import clock
from ocp.errors import InputError
from ocp.multifloat import mf_matmul, mf_to_float, multifloat
from ocp.rounding import (ETA, MULTIFLOAT_REL, UNDERFLOW_BOUND, UNIT_ROUNDOFF as U, gamma,
                          power_of_two_scaling, round_up, scale_exactly)

from ..interior.newton import cholesky_ok

__all__ = ["Verdict", "definite_verdict", "norm2_bound", "error_bound", "BALL_MAX_DIM",
           "CONGRUENCE_MAX_DIM", "CONGRUENCE", "PRECISIONS", "higher_precision", "as_parts",
           "scaled_stage", "congruence_stage", "ball_stage", "ball_cholesky", "ball_witness",
           "negative_witness",
           "mf_sum",
           "mf_product", "quadratic_form", "offset_error_bound", "unscaled"]

#: largest dimension the ball-arithmetic stage is tried on (its diagonal blocks are
#: factorised entry by entry in Python, the rest in C): where a chain's many link proofs
#: escalate, each attempt costs about a tenth of a second here
BALL_MAX_DIM = 160
#: the precisions of the ball-arithmetic stage, tried in turn
BALL_BITS = (512, 1024)
#: the block size of its Cholesky factorisation
BALL_BLOCK = 32
#: FLINT's working precision is global to the process: one ball stage at a time
_BALL_LOCK = threading.Lock()
#: largest dimension the congruence stage is tried on (two three-term products of n^3)
CONGRUENCE_MAX_DIM = 2048
CONGRUENCE = "double-double congruence"
#: the stages, cheapest first
PRECISIONS = ("double", "double-double", CONGRUENCE) + tuple(f"arb-{b}" for b in BALL_BITS)


@dataclass(frozen=True)
class Verdict:
    """A proof, a disproof or "undecided", about the float arrays given.

    Attributes
    ----------
    holds : bool or None
        True: proven; False: proven to fail; None: undecided at every precision tried.
    precision : str
        The precision that decided it ("double", "double-double", "arb-512"), or the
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


def higher_precision(a, b):
    """The higher of two stages' precisions (a verdict is as strong as its weakest proof, and
    needed the precision of its hardest)."""
    return max(a, b, key=PRECISIONS.index)


def _rump_beta(diag, n, u=U):
    """Rump's bound: a completed floating-point Cholesky of a symmetric matrix with this
    diagonal has lambda_min >= -beta (padded by 1.25 for the rounding of beta itself), with
    the term 4 (n + 1) (2 (n + 2) + max A_ii) eta that gradual underflow adds (Rump 2006,
    Theorem 2.3)."""
    g = gamma(n + 1, u)
    a = np.abs(diag)
    under = 4 * (n + 1) * (2 * (n + 2) + (float(a.max()) if n else 0.0)) * ETA
    return 1.25 * g / (1 - 2 * g) * float(np.sum(a)) * (1 + 4 * u) + 2 * under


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


#: Largest exponent of the diagonal scaling's powers of two: d_i^2 stays below 2^1000.
_MAX_D_EXPONENT = 500


def _scaling(diag):
    """Powers of two d_i with d_i^2 diag_i in [1, 4) (1 where diag_i <= 0), the exponents
    capped at +-500, so that D A D is formed exactly up to underflow and max d_i^2 is
    finite."""
    d = np.ones_like(diag)
    pos = np.isfinite(diag) & (diag > 0)
    k = -((np.frexp(diag[pos])[1] - 1) // 2)
    d[pos] = np.ldexp(1.0, np.clip(k, -_MAX_D_EXPONENT, _MAX_D_EXPONENT))
    return d


def _above_underflow(margin):
    """A proven margin carried into other units, or None where it fell to the underflow
    level: there its rounding is no longer relative, and it would prove nothing."""
    return float(margin) if margin is not None and margin > UNDERFLOW_BOUND else None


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
        return x / self.dmax2     # a power of two: exact unless it underflows


def scaled_stage(A, E=None, e=0.0):
    """The Cholesky test on A (exactly symmetric floats) within ``E`` (entrywise) plus ``e``
    (a 2-norm bound) of the true matrix, run on D A D (see the module)."""
    n = A.shape[0]
    d = _scaling(np.diag(A).copy())
    dd = np.outer(d, d)
    B = A * dd          # exact up to underflow: UNDERFLOW_BOUND per entry, in eB
    dmax2 = float(d.max()) ** 2
    eB = dmax2 * float(e) + n * UNDERFLOW_BOUND
    if E is not None:
        eB += round_up(np.linalg.norm(E * dd, "fro"), n + 8)
    finite = bool(np.all(np.isfinite(B)))
    lam = float(np.linalg.eigvalsh(B)[0]) if n and finite else float("nan")
    margin, level = (_cholesky_stage(np.diag(B).copy(), eB, lam, _double_shift(B)) if finite
                     else (None, float("inf")))
    # dmax2 is a power of two: the quotient is exact above the underflow level
    return _Scaled(_above_underflow(None if margin is None else margin / dmax2), level / dmax2, lam,
                   _rump_beta(np.diag(B), n), B, d, dmax2)


def _double_shift(A):
    n = A.shape[0]

    def try_shift(s):
        As = A - s * np.eye(n)
        return np.diag(As).copy() if cholesky_ok(As) else None
    return try_shift


def negative_witness(apply, v, err):
    """A proven bound v^T A v / v^T v < 0, from ``apply(v) -> (q, q_err)``, else None.

    Every rounding is taken outward: v^T v by gamma_{n+2} above, the numerator's two sums
    towards zero's other side, and the negative quotient towards zero."""
    q, q_err = apply(v)
    vv_hi = float(v @ v) * (1 + gamma(v.size + 2))
    num = q + q_err + err * vv_hi
    num = num + 4 * U * abs(num) + ETA          # the sums rounded up, past their rounding
    if not num < 0:
        return None
    bound = num / vv_hi * (1 - 2 * U)            # negative: towards zero is up
    return float(bound) if bound < -UNDERFLOW_BOUND else None


def mf_sum(parts):
    s = parts[-1]
    for c in reversed(parts[:-1]):
        s = c + s
    return s


def mf_product(A, B):
    """A @ B in three-term multi-float and the bound on its error (entrywise)."""
    P = mf_matmul(A, B, 3)
    inner = A.shape[1]
    bound = MULTIFLOAT_REL * inner * np.abs(A).max(axis=1, keepdims=True) \
        * np.abs(B).max(axis=0, keepdims=True) + UNDERFLOW_BOUND
    return P, bound


def norm2_bound(Z):
    """An upper bound on ||Z||_2: sqrt(||Z||_1 ||Z||_inf), rounded up."""
    a = np.abs(Z)
    return round_up(np.sqrt(float(a.sum(axis=0).max()) * float(a.sum(axis=1).max())), Z.shape[0] + 8)


def congruence_stage(parts, E=None, e=0.0):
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
    A3 = tuple(p * dd for p in A3)          # powers of two: exact up to underflow
    E = (0.0 if E is None else E * dd) + UNDERFLOW_BOUND
    e = e * dmax2
    if not all(np.all(np.isfinite(p)) for p in A3) or np.abs(A3[0]).max() > 2.0 ** 64:
        # beyond the error-free products' range; a definite D A D has |b_ij| < 4 anyway
        return None, float("inf")
    m, level = _congruence_scaled(A3, E, e)
    return _above_underflow(None if m is None else m / dmax2), level / dmax2


def _congruence_scaled(A3, E, e):
    """:func:`congruence_stage` on the three-term A3, already scaled."""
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
          * 1.01 + Za @ Ab + UNDERFLOW_BOUND) * (1 + (n + 8) * U)
    B3 = mf_matmul(ZA, Z.T, 3)
    b2 = (MULTIFLOAT_REL * n * np.abs(ZA[0]).max(axis=1, keepdims=True) * Za.max(axis=1)[None, :]
          * 1.01 + b1 @ Za.T + UNDERFLOW_BOUND) * (1 + (n + 8) * U)
    Bs = mf_to_float(B3)
    B = (Bs + Bs.T) * 0.5     # exact halving; the sum rounds once (u |B| below)
    EB = ((b2 + b2.T) * 0.5 + 2 * U * (np.abs(B) + np.abs(Bs))) * (1 + 8 * U)
    st = scaled_stage(B, EB, zn2 * e)
    # lambda_min(A) >= lambda_min(B) / ||Z||_2^2 (x = Z^T y: x^T A x = ... >= lam_B |y|^2)
    return (_above_underflow(None if st.margin is None else st.margin / zn2 * (1 - 4 * U)),
            st.level / zn2)


def _arb_sum(parts):
    """The exact sum of the float arrays ``parts`` as an arb matrix at the working precision
    (an entry that does not fit is rounded into a ball that contains it)."""
    import flint
    n = parts[0].shape[0]
    M = flint.arb_mat(n, n)
    for i in range(n):
        for j in range(n):
            v = flint.arb(float(parts[0][i, j]))
            for p in parts[1:]:
                v = v + flint.arb(float(p[i, j]))
            M[i, j] = v
    return M


def _arb_block(M, rows, cols):
    import flint
    out = flint.arb_mat(len(rows), len(cols))
    for a, i in enumerate(rows):
        for b, j in enumerate(cols):
            out[a, b] = M[i, j]
    return out


def ball_cholesky(M, block=None):
    """Whether every pivot of the Cholesky factorisation of the exact symmetric matrix that the
    arb matrix M encloses is positive, proven in ball arithmetic (python-flint, FLINT's arb):
    "positive", "negative" (a pivot certainly <= 0) or "undecided" (a pivot's ball contains
    0), and the largest pivot radius. Blocked by ``block``: each diagonal block factorised
    entry by entry, the panel and the Schur complement by arb_mat's products and inverse
    (in C). The pivots of the blocks are those of the whole matrix, so all positive means
    the matrix is positive definite."""
    block = block or BALL_BLOCK
    T, radius = M, 0.0
    while T.nrows() > 0:
        k, r = min(block, T.nrows()), T.nrows() - min(block, T.nrows())
        A = _arb_block(T, range(k), range(k))
        L = type(M)(k, k)
        for j in range(k):
            piv = A[j, j]
            for t in range(j):
                piv -= L[j, t] * L[j, t]
            radius = max(radius, float(piv.rad()))
            if not piv > 0:
                return ("negative" if piv <= 0 else "undecided"), radius
            d = piv.sqrt()
            L[j, j] = d
            for i in range(j + 1, k):
                v = A[i, j]
                for t in range(j):
                    v -= L[i, t] * L[j, t]
                L[i, j] = v / d
        if r == 0:
            break
        P = _arb_block(T, range(k, k + r), range(k)) * L.inv().transpose()
        T = _arb_block(T, range(k, k + r), range(k, k + r)) - P * P.transpose()
    return "positive", radius


def ball_stage(parts, e, lam_hat):
    """(margin, level, precision): the positive definiteness of the exact sum A of the float
    arrays ``parts``, up to a 2-norm formation error ``e``, by :func:`ball_cholesky` of
    A - s I at the precisions :data:`BALL_BITS` in turn (a higher one only where a pivot's
    ball, not its sign, left it undecided). The shifts s are 9/10 and 1/2 of the way from e
    to ``lam_hat``, double's estimate of lambda_min(A), and where that has no sign or its
    shifts fail, to an estimate by inverse iteration at the working precision;
    A - s I > 0 proves lambda_min(A_true) > s - e, the margin. ``level`` is e plus the
    largest pivot radius."""
    import flint
    level = float(e)
    with _BALL_LOCK:
        for bits in BALL_BITS:
            with flint.ctx.workprec(bits):
                A = _arb_sum(parts)
                # double's estimate first, where it has a sign; then, where its shifts fail
                # by a pivot's sign, one from inverse iteration at this precision
                estimates, own = ([lam_hat] if lam_hat > e else []), False
                verdict = "negative"
                while verdict == "negative":
                    if not estimates:
                        if own:     # a sign at this precision's own estimate: no precision helps
                            return None, level, _ball_name(bits)
                        own = True
                        estimates.append(_inverse_iteration(A, parts)[0])
                        if not estimates[-1] > e:
                            return None, level, _ball_name(bits)
                    lam = estimates.pop()
                    for s in (e + 0.9 * (lam - e), e + 0.5 * (lam - e)):
                        verdict, radius = ball_cholesky(_shifted(A, s))
                        level = max(level, float(e) + radius)
                        if verdict == "positive":
                            return (_above_underflow((float(s) - e) * (1 - 4 * U)), level,
                                    _ball_name(bits))
                        if verdict == "undecided":     # a ball's width: the next precision
                            break
    return None, level, _ball_name(BALL_BITS[-1])


def _shifted(A, s):
    """A - s I in ball arithmetic (s a float, exact as a ball)."""
    import flint
    As = A.__class__(A)
    for i in range(As.nrows()):
        As[i, i] = As[i, i] - flint.arb(float(s))
    return As


#: Inverse-iteration steps of the least eigenvalue's estimate in ball arithmetic.
INVERSE_ITERATIONS = 3


def _inverse_iteration(A, parts):
    """(estimate, vector as floats): the eigenvalue of A nearest zero and its eigenvector, by
    inverse iteration at the working precision from the rounding's least eigenvector (an
    estimate, not a bound: where it lies below the rounding level of double, the rounding's
    own estimate has no sign). The ball stage's shifts are taken from it, and its witness;
    the proofs are the factorisation's and the quadratic form's. The vector is None where A
    is singular at the working precision."""
    import flint
    n = A.nrows()
    Af = sum(parts[1:], parts[0])
    v = np.linalg.eigh((Af + Af.T) / 2)[1][:, 0]
    x = flint.arb_mat([[float(t)] for t in v])
    est, vec = -1.0, None
    for _ in range(INVERSE_ITERATIONS):
        try:
            y = A.solve(x)
        except ZeroDivisionError:      # A is numerically singular at this precision
            return est, vec
        norm = sum((y[i, 0] * y[i, 0] for i in range(n)), flint.arb(0)).sqrt()
        x = y * (1 / norm)
        est = float((x.transpose() * A * x)[0, 0].mid())
        vec = np.array([float(x[i, 0].mid()) for i in range(n)])
    return est, vec


def ball_witness(parts):
    """A candidate vector v with v^T A v < 0 for the exact sum A of ``parts``: the eigenvector
    of its eigenvalue nearest zero by inverse iteration in ball arithmetic at
    BALL_BITS[0] bits (None where A is singular there). Only a candidate: the proof is
    :func:`negative_witness`'s, on the exact sum."""
    import flint
    with _BALL_LOCK, flint.ctx.workprec(BALL_BITS[0]):
        est, vec = _inverse_iteration(_arb_sum(parts), parts)
    return vec if est < 0 else None


def _ball_name(bits):
    return f"arb-{bits}"


def definite_verdict(A, formation_error=0.0, *, parts=None, escalate=True):
    """Whether every symmetric A_true with ||A_true - A||_2 <= formation_error is positive
    definite, proven for the float array A.

    Parameters
    ----------
    A : (n, n) array, exactly symmetric
    formation_error : float
        A bound on ||A_true - A||_2 (0: A is the matrix itself); with ``parts``, on
        ||A_true - sum(parts)||_2.
    parts : list of arrays, optional
        A multi-float whose exact sum is A_true up to ``formation_error``. A is then its
        rounding: the stages in double add that rounding to the error, and the multi-float
        and ball-arithmetic stages work on the sum itself.
    escalate : bool
        Try ball arithmetic where double precision cannot decide.

    Returns
    -------
    Verdict
        About A_true itself; a matrix outside the safe range is decided on 2^k A (the
        detail says so) and the margin carried back, rounded down.

    Raises
    ------
    InputError
        A not square, symmetric and non-empty; a negative or NaN ``formation_error``.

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
    parts = None if parts is None else as_parts(parts)
    k = power_of_two_scaling(A, *(parts or ()))
    if k == 0:
        return _definite(A, formation_error, parts, escalate, t0)
    # outside the safe range: decided on 2^k A, exactly scaled up to underflow (counted)
    A, exact = scale_exactly(A, k)
    scaled = [scale_exactly(p, k) for p in parts or ()]
    exact = exact and all(ok for _, ok in scaled)
    e = float(np.ldexp(formation_error, k)) + (0.0 if exact and k > 0 else
                                                (1 + A.shape[0] * (1 + len(scaled))) * ETA)
    return unscaled(_definite(A, e, None if parts is None else [p for p, _ in scaled],
                              escalate, t0), k)


def _definite(A, formation_error, parts, escalate, t0):
    """:func:`definite_verdict` on a matrix in the safe range. With ``parts`` the stages in
    double work on their rounding A, within ``formation_error`` plus A's own rounding of
    the parts' sum; the multi-float and ball stages work on the parts themselves."""
    n = A.shape[0]
    e_A = formation_error
    if parts is not None:     # A is the parts' sum rounded to double: u |A| per entry, twice
        e_A = round_up(formation_error + 2 * U * float(np.linalg.norm(A, "fro"))
                       + n * UNDERFLOW_BOUND)
    st = scaled_stage(A, e=e_A)
    if st.margin is not None:
        return Verdict(True, "double", st.margin, st.level, clock.now() - t0)
    # a witness's quadratic form, on the exact matrix
    form = (functools.partial(quadratic_form, A) if parts is None else
            functools.partial(_parts_quadratic_form, parts))
    if st.lam < 0:
        neg = negative_witness(form, st.witness(), formation_error)
        if neg is not None:
            return Verdict(False, "double-double", neg, st.level, clock.now() - t0,
                           "a vector v with v^T A v < 0")
    level = st.level
    if escalate and n <= CONGRUENCE_MAX_DIM and st.lam > -2 * st.level * st.dmax2:
        m2, l2 = congruence_stage(parts if parts is not None else [A], e=formation_error)
        if m2 is not None:
            return Verdict(True, CONGRUENCE, m2, l2, clock.now() - t0)
    tried = "double"
    if escalate and n <= BALL_MAX_DIM:
        dd = np.outer(st.d, st.d)
        src = [p * dd for p in (parts if parts is not None else [A])]
        m2, l2, tried = ball_stage(src, st.dmax2 * formation_error, st.lam)
        if _above_underflow(None if m2 is None else st.in_A(m2)) is not None:
            return Verdict(True, tried, st.in_A(m2), st.in_A(l2), clock.now() - t0)
        level = st.in_A(l2)
        v = ball_witness(src)     # in D A D's coordinates: x = D v for A
        neg = None if v is None else negative_witness(form, v * st.d, formation_error)
        if neg is not None:
            return Verdict(False, tried, neg, level, clock.now() - t0,
                           "a vector v with v^T A v < 0, from inverse iteration in ball "
                           "arithmetic")
    return Verdict(None, tried, st.in_A(st.lam), level, clock.now() - t0,
                   f"lambda_min estimate {st.in_A(st.lam):.3e} within the rounding level "
                   f"{level:.3e}")


def unscaled(v, k):
    """The verdict ``v`` about 2^k A as one about A: its margin and level divided by 2^k, each
    rounded the safe way (a proven lower bound down, an upper bound or a level up)."""
    if k == 0:
        return v

    def rounded(x, up):
        y = float(np.ldexp(x, -k))
        if np.isfinite(x) and (np.ldexp(y, k) < x if up else np.ldexp(y, k) > x):
            y = float(np.nextafter(y, np.inf if up else -np.inf))
        return y
    margin = v.margin
    if v.holds is True:
        margin = max(rounded(margin, False), 0.0)
    elif v.holds is False:
        margin = min(rounded(margin, True), 0.0)
    else:
        margin = float(np.ldexp(margin, -k))
    return Verdict(v.holds, v.precision, margin, rounded(v.level, True), v.seconds,
                   v.detail + ("; " if v.detail else "") + f"decided on 2^{k} times the matrix")


def _parts_quadratic_form(parts, v):
    """(v^T A v, a bound on its error) for A the exact sum of ``parts``."""
    forms = [quadratic_form(p, v) for p in parts]
    q = sum(f[0] for f in forms)
    return q, round_up(sum(f[1] for f in forms) + gamma(len(forms)) * sum(abs(f[0]) for f in forms))


def quadratic_form(A, v):
    """(v^T A v, a bound on its error), the products in three-term multi-float."""
    n = A.shape[0]
    y, yb = mf_product(A, v[:, None])
    q = mf_matmul(v[None, :], y, 3)
    ya = np.abs(mf_sum(list(y)))[:, 0]
    err = (float(np.abs(v) @ yb[:, 0]) + MULTIFLOAT_REL * n * float(np.abs(v).max())
           * float(ya.max()) + UNDERFLOW_BOUND)
    return float(mf_sum(list(q))[0, 0]), round_up(err, n + 8)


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


def offset_error_bound(offset_error, shape):
    """(entrywise bound or None, 2-norm bound) from a scalar or an array ``offset_error``."""
    oe = error_bound(offset_error, "offset_error", shape)
    if np.ndim(oe) == 0:
        return None, oe
    return oe, 0.0


def as_parts(A):
    return tuple(np.asarray(p, dtype=float) for p in (A if isinstance(A, (tuple, list)) else (A,)))
