"""Double-double matrix arithmetic on top of BLAS, for residuals that double cannot resolve.

A double-double (dd) matrix is a pair ``(hi, lo)`` of float64 arrays with
``|lo| <= ulp(hi) / 2`` representing ``hi + lo`` (about 106 significant bits,
unit roundoff ~1.2e-32). Products use the error-free splitting of Ozaki, Ogita,
Oishi and Rump: each operand is cut into slices whose pairwise products, summed
over the inner dimension, are exact in double, so a dd product is a handful of
ordinary ``@`` calls (BLAS) plus error-free additions. Used by
:func:`ocp.riccati.dual_double_double_riccati` where ||P|| approaches
1/eps_80 and even 80-bit residuals are noise.

References
----------
T. Ogita, S. M. Rump, S. Oishi, Accurate sum and dot product, SIAM J. Sci.
Comput. 26 (2005). K. Ozaki, T. Ogita, S. Oishi, S. M. Rump, Error-free
transformations of matrix multiplication by using fast routines of matrix
multiplication and its applications, Numer. Algorithms 59 (2012) 95-118.
S. M. Rump, Inversion of extremely ill-conditioned matrices in floating-point,
Japan J. Indust. Appl. Math. 26 (2009) 249-277.
"""

import math

import numpy as np

__all__ = ["two_sum", "dd", "dd_add", "dd_matmul", "dd_to_float", "dd_solve_refined"]

_BITS = 53          # significand bits of float64
_TARGET_BITS = 108  # accuracy of a dd product, relative to the row/column maxima


def two_sum(a, b):
    """Error-free sum: ``s + e == a + b`` exactly with ``s = fl(a + b)`` (Knuth)."""
    s = a + b
    bb = s - a
    e = (a - (s - bb)) + (b - bb)
    return s, e


def dd(x):
    """A float array as a dd pair ``(x, 0)``; a dd pair is returned unchanged."""
    if isinstance(x, tuple):
        return x
    x = np.asarray(x, dtype=float)
    return x, np.zeros_like(x)


def dd_add(x, y):
    """``x + y`` for dd pairs (or float arrays), renormalised."""
    (xh, xl), (yh, yl) = dd(x), dd(y)
    s, e = two_sum(xh, yh)
    e = e + (xl + yl)
    return two_sum(s, e)


def dd_to_float(x):
    """Nearest float64 array of a dd pair."""
    xh, xl = dd(x)
    return xh + xl


def _slices(M, inner, axis):
    """Cut float array ``M`` into slices with ``M == sum(slices)`` exactly.

    Slice entries are multiples of ``2**(t + beta - 52)`` where ``2**t`` bounds the
    row (``axis=1``) or column (``axis=0``) maximum, so every slice has at most
    ``53 - beta`` leading bits relative to that maximum, and a product of two
    slices summed over ``inner`` terms is exact (Ozaki et al. 2012, Alg. 3).
    """
    beta = math.ceil((_BITS + math.log2(max(inner, 1))) / 2)
    rho = _BITS - beta
    count = math.ceil(_TARGET_BITS / rho) + 1
    out, rest = [], np.array(M, dtype=float)
    for _ in range(count):
        mu = np.max(np.abs(rest), axis=axis, keepdims=True)
        if not np.any(mu):
            break
        with np.errstate(divide="ignore"):
            tau = np.where(mu > 0, np.ceil(np.log2(np.where(mu > 0, mu, 1.0))), 0.0)
        sigma = np.where(mu > 0, np.ldexp(1.0, (tau + beta).astype(int)), 0.0)
        piece = (rest + sigma) - sigma
        out.append(piece)
        rest = rest - piece
    return out, rho


def _exact_products(A, B):
    """``A @ B`` for float arrays as a dd pair, accurate to ~2**-108 of |A| |B|."""
    inner = A.shape[1]
    sa, rho = _slices(A, inner, axis=1)
    sb, _ = _slices(B, inner, axis=0)
    count = math.ceil(_TARGET_BITS / rho) + 1
    hi = np.zeros((A.shape[0], B.shape[1]))
    lo = np.zeros_like(hi)
    # largest terms last would be better for rounding, but each term is exact and
    # two_sum keeps the error: order does not matter beyond the lo accumulation
    for i, Ai in enumerate(sa):
        for j, Bj in enumerate(sb):
            if i + j >= count:
                break
            hi, e = two_sum(hi, Ai @ Bj)
            lo = lo + e
    return two_sum(hi, lo)


def dd_matmul(x, y):
    """``x @ y`` for dd pairs or float arrays, as a dd pair.

    The hi parts are multiplied error-free (:func:`_exact_products`); the cross
    terms with the lo parts are ~eps times smaller and need double accuracy only.

    ``x^2 - 1 - 2^-39 = 2^-80`` for ``x = 1 + 2^-40``, which double rounds to 0:

    >>> import numpy as np
    >>> x = 1 + 2.0 ** -40
    >>> A = np.array([[x, 1 + 2.0 ** -39]]); B = np.array([[x], [-1.0]])
    >>> float((A @ B)[0, 0]), float(sum(dd_matmul(A, B))[0, 0]) == 2.0 ** -80
    (0.0, True)
    """
    (xh, xl), (yh, yl) = dd(x), dd(y)
    hi, lo = _exact_products(xh, yh)
    cross = xh @ yl + xl @ yh
    return dd_add((hi, lo), cross)


def dd_solve_refined(X, C, *, steps=6, tol=None):
    """Solve ``X Y = C`` (X a dd pair, C floats or dd) to dd accuracy, columnwise.

    Rump's preconditioner makes this work beyond cond(X) ~ 1/eps: ``Y0 = inv(X_hi)``
    is inaccurate, but ``S = X Y0`` (formed in dd) has condition ~ eps cond(X), so
    ``Z = Y0 inv(fl(S))`` satisfies ||I - X Z|| << 1 for cond(X) up to ~1e30. Then
    iterative refinement ``Y <- Y + Z (C - X Y)`` with the residual in dd converges
    linearly at that rate; each column's error ends near
    ||X^{-1}|| * u_dd * |X| |y|, i.e. relative to that column's own size.

    Returns
    -------
    Y : dd pair
    history : list of float
        Max-norm of the dd residual ``C - X Y`` after each step, relative to |X| |Y|.
    """
    Xh, Xl = dd(X)
    C = dd(C)
    Y0 = np.linalg.inv(Xh)
    S = dd_to_float(dd_matmul((Xh, Xl), Y0))
    # Z stays dd: rounded to double it is off by eps |Z| ~ eps ||X^-1||, which for
    # cond(X) > 1/eps is no preconditioner at all
    Z = dd_matmul(Y0, np.linalg.inv(S))
    Y = dd_matmul(Z, C)
    hist = []
    absX = np.abs(Xh)
    for _ in range(steps):
        XY = dd_matmul((Xh, Xl), Y)
        Rh, Rl = dd_add(C, (-XY[0], -XY[1]))
        scale = absX @ np.abs(Y[0]) + np.abs(dd_to_float(C))
        hist.append(float(np.max(np.abs(Rh) / np.where(scale > 0, scale, 1.0))))
        if tol is not None and hist[-1] <= tol:
            break
        Y = dd_add(Y, dd_matmul(Z, (Rh, Rl)))
    return Y, hist
