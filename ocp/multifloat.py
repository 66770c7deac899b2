"""Multi-float (double-double, triple-double) matrix arithmetic on top of BLAS.

A multi-float of ``k`` terms is a tuple of float64 arrays ``(x0, x1, ..., x_{k-1})``,
largest first, representing their exact sum: about 53 k significant bits (unit
roundoff ~1.2e-32 for k = 2, ~1.5e-48 for k = 3). Products use the error-free
splitting of Ozaki, Ogita, Oishi and Rump: each operand is cut into slices whose
pairwise products, summed over the inner dimension, are exact in double, so a
product is a set of ordinary ``@`` calls (BLAS) plus error-free additions
(:func:`two_sum`). Used by :func:`ocp.riccati.dual_multifloat_riccati`, where
||P|| is so far beyond 1/eps that even 80-bit residuals are noise.

References
----------
T. Ogita, S. M. Rump, S. Oishi, Accurate sum and dot product, SIAM J. Sci.
Comput. 26 (2005) 1955-1988. K. Ozaki, T. Ogita, S. Oishi, S. M. Rump,
Error-free transformations of matrix multiplication by using fast routines of
matrix multiplication and its applications, Numer. Algorithms 59 (2012) 95-118.
S. M. Rump, Inversion of extremely ill-conditioned matrices in floating-point,
Japan J. Indust. Appl. Math. 26 (2009) 249-277.
"""

import math

import numpy as np
from scipy import sparse as _sparse

from .settings import DEFAULTS

__all__ = ["two_sum", "two_prod", "mf_sub_scaled", "multifloat", "mf_add", "mf_neg",
           "mf_transpose", "mf_matmul", "mf_to_float", "mf_solve_refined", "unit_roundoff"]

_BITS = 53   # significand bits of float64
#: most passes of Rump's preconditioner in :func:`mf_solve_refined` (each gains ~1/eps
#: of condition number)
PRECONDITIONER_PASSES = DEFAULTS.multifloat_preconditioner_passes


def unit_roundoff(terms):
    """Unit roundoff of a ``terms``-term multi-float, 2**(-53 terms)."""
    return 2.0 ** (-_BITS * terms)


def two_sum(a, b):
    """Error-free sum: ``s + e == a + b`` exactly with ``s = fl(a + b)`` (Knuth)."""
    s = a + b
    bb = s - a
    if np.ndim(s) == 0:
        return s, (a - (s - bb)) + (b - bb)
    t = s - bb          # in place below: the arrays are large and this is the hot loop
    np.subtract(a, t, out=t)
    np.subtract(b, bb, out=bb)
    np.add(t, bb, out=t)
    return s, t


def _split(a):
    """Veltkamp's split: ``a == hi + lo`` exactly, each with at most 26 significant bits."""
    c = 134217729.0 * a          # 2^27 + 1
    hi = c - (c - a)
    return hi, a - hi


def two_prod(a, b):
    """Error-free product: ``p + e == a * b`` exactly with ``p = fl(a * b)`` (Dekker), for
    scalars or arrays (broadcast); no overflow or underflow in the products assumed."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    p = a * b
    ah, al = _split(a)
    bh, bl = _split(b)
    e = ((ah * bh - p) + ah * bl + al * bh) + al * bl
    return p, e


def mf_sub_scaled(A, c, B, terms=3):
    """``A - c B`` exactly (floats A, B and a float scalar c) as a ``terms``-term multi-float:
    c B by :func:`two_prod`, the difference by error-free renormalisation."""
    p, e = two_prod(c, B)
    return mf_renormalise([np.asarray(A, dtype=float), -p, -e], terms)


def multifloat(x, terms=2, renormalise=False):
    """A float array as a ``terms``-term multi-float; a tuple is padded or renormalised
    (a tuple of ``terms`` arrays is taken as normalised unless ``renormalise``)."""
    if isinstance(x, tuple):
        return x if len(x) == terms and not renormalise else mf_renormalise(list(x), terms)
    x = np.asarray(x, dtype=float)
    return (x,) + tuple(np.zeros_like(x) for _ in range(terms - 1))


def _vecsum_extract(parts, count):
    """``count`` leading components of the exact sum of ``parts`` by VecSum passes.

    Each pass sums the remaining errors error-free and keeps the rounded sum; what is
    left after ``count`` passes (~eps**count of sum |parts|) is dropped. Under
    cancellation the components may overlap; :func:`mf_renormalise` fixes that.
    """
    out, rest = [], list(parts)
    for _ in range(count):
        if not rest:
            break
        s, errs = rest[0], []
        for p in rest[1:]:
            s, e = two_sum(s, p)
            errs.append(e)
        out.append(s)
        rest = errs
    return out


#: Entries per row block of :func:`mf_renormalise` on large matrices: its error-free sums are
#: elementwise, so a block's whole chain runs on arrays that stay in cache, where the same
#: chain on whole matrices streams each of its many passes through memory.
RENORMALISE_BLOCK = 1 << 14


def mf_renormalise(parts, terms):
    """``terms`` non-overlapping components (largest first) of the exact sum of ``parts``.

    Extraction to ``terms + 1`` components, then two VecSum sweeps over those few
    (smallest first) so that each component lies below half an ulp of the previous one
    even after cancellation. Every operation is elementwise, so a large matrix is done
    by blocks of rows, with the same floats.
    """
    first = parts[0]
    if (np.ndim(first) != 2 or first.size <= 2 * RENORMALISE_BLOCK
            or any(np.shape(p) != first.shape for p in parts)):
        return _renormalise_entries(parts, terms)
    rows = max(1, RENORMALISE_BLOCK // first.shape[1])
    out = tuple(np.empty(first.shape) for _ in range(terms))
    for i in range(0, first.shape[0], rows):
        block = _renormalise_entries([p[i:i + rows] for p in parts], terms)
        for o, b in zip(out, block):
            o[i:i + rows] = b
    return out


def _renormalise_entries(parts, terms):
    """:func:`mf_renormalise` on arrays taken whole."""
    c = _vecsum_extract(parts, terms + 1)
    p = c[::-1]
    out = []
    for _ in range(terms):
        if not p:
            break
        for _ in range(2):
            for i in range(1, len(p)):
                p[i], p[i - 1] = two_sum(p[i], p[i - 1])
        out.append(p[-1])
        p = p[:-1]
    zero = np.zeros_like(parts[0])
    return tuple(out) + tuple(zero for _ in range(terms - len(out)))


def mf_add(x, y, terms=2):
    """``x + y`` for multi-floats (or float arrays), renormalised to ``terms`` components."""
    return mf_renormalise(list(multifloat(x, terms)) + list(multifloat(y, terms)), terms)


def mf_neg(x):
    return tuple(-c for c in x)


def mf_transpose(x):
    return tuple(c.T for c in x)


def mf_to_float(x):
    """Nearest float64 array of a multi-float (components summed smallest first)."""
    if not isinstance(x, tuple):
        return np.asarray(x, dtype=float)
    s = x[-1]
    for c in reversed(x[:-1]):
        s = c + s
    return s


def _slices(M, inner, axis, bits):
    """Cut float array ``M`` into slices with ``M == sum(slices) + rest`` exactly.

    Slice entries are multiples of ``2**(t + beta - 52)`` where ``2**t`` bounds the
    row (``axis=1``) or column (``axis=0``) maximum, so every slice has at most
    ``53 - beta`` leading bits relative to that maximum, and a product of two
    slices summed over ``inner`` terms is exact (Ozaki et al. 2012, Alg. 3).
    Enough slices are cut to resolve ``bits`` bits below the maxima.
    """
    beta = math.ceil((_BITS + math.log2(max(inner, 1))) / 2)
    rho = _BITS - beta
    out, rest = [], np.array(M, dtype=float)
    for _ in range(math.ceil(bits / rho) + 1):
        mu = np.max(np.abs(rest), axis=axis, keepdims=True)
        if not np.any(mu):
            break
        tau = np.ceil(np.log2(np.where(mu > 0, mu, 1.0)))
        sigma = np.where(mu > 0, np.ldexp(1.0, (tau + beta).astype(int)), 0.0)
        piece = (rest + sigma) - sigma
        out.append(piece)
        rest = rest - piece
    return out, rho


def _exact_product(A, B, terms):
    """``A @ B`` for float arrays as a ``terms``-term multi-float.

    Accurate to ~2**(-53 terms) of ``inner * max|A[i, :]| * max|B[:, j]|`` per entry:
    the slices are cut relative to row and column maxima, so an entry far below its
    row's maximum is resolved only to that absolute level. With ``terms = 1`` it is
    the plain product.
    """
    if terms == 1:
        return (A @ B,)
    bits = _BITS * terms + 2
    inner = A.shape[1]
    sa, rho = _slices(A, inner, 1, bits)
    sb, _ = _slices(B, inner, 0, bits)
    # slice i is below 2**(-rho i) of its row (column) maximum: pairs with
    # i + j >= count contribute below 2**-bits
    count = math.ceil(bits / rho)
    acc = [np.zeros((A.shape[0], B.shape[1])) for _ in range(terms)]
    matmul = _structured_matmul(A, B)
    for i, Ai in enumerate(sa):
        for j, Bj in enumerate(sb):
            if i + j >= count:
                break
            # a pair below 2**(-53 L) of the maxima enters at component L: the sum stays
            # exact, and the last component, the only one rounded, stays of the size the
            # carries from above give it (the error-free sums are the hot loop)
            _accumulate(acc, matmul(Ai, Bj), min(rho * (i + j) // _BITS, terms - 1))
    return mf_renormalise(acc, terms)


#: Share of a row's (column's) entries above which it is multiplied densely by
#: :func:`_structured_matmul`; the other nonzeros go through a sparse product.
DENSE_LINE_SHARE = 0.25
#: A sparse product's cost per nonzero and right-hand column, in dense (BLAS) multiply-adds:
#: it runs without blocking or vector units.
SPARSE_COST = 4.0
#: Largest share of the dense product's work at which the split product is used.
STRUCTURED_MAX_SHARE = 0.5


class _SplitOperand:
    """A matrix cut into its dense rows, then its dense columns (in the rest) and a sparse
    remainder, so that a product with any matrix of its zero pattern runs the dense parts
    in BLAS and the remainder as a sparse product."""

    def __init__(self, M):
        nz = M != 0
        r, k = M.shape
        self.rows = np.flatnonzero(nz.sum(axis=1) > DENSE_LINE_SHARE * k)
        self.rest = np.setdiff1d(np.arange(r), self.rows)
        sub = nz[self.rest]
        self.cols = np.flatnonzero(sub.sum(axis=0) > DENSE_LINE_SHARE * max(len(self.rest), 1))
        sub[:, self.cols] = False
        self.ri, self.ci = np.nonzero(sub)   # the remainder's entries, row by row
        self.shape = (len(self.rest), k)
        self.work = (len(self.rows) * k + len(self.rest) * len(self.cols)
                     + SPARSE_COST * len(self.ri)) / max(M.size, 1)

    def matmul(self, X, Y):
        """X @ Y for X of this operand's zero pattern."""
        out = np.zeros((X.shape[0], Y.shape[1]))
        if len(self.rows):
            out[self.rows] = X[self.rows] @ Y
        if not len(self.rest):
            return out
        part = (X[np.ix_(self.rest, self.cols)] @ Y[self.cols] if len(self.cols)
                else np.zeros((len(self.rest), Y.shape[1])))
        if len(self.ri):
            S = _sparse.csr_matrix((X[self.rest[self.ri], self.ci], (self.ri, self.ci)),
                                        shape=self.shape)
            part += S @ Y
        out[self.rest] = part
        return out


def _structured_matmul(A, B):
    """``A @ B`` for the slices of A and B (whose zero entries are A's and B's), split by
    :class:`_SplitOperand` on the sparser of the two where that is at most
    :data:`STRUCTURED_MAX_SHARE` of the dense work. Every partial sum of a slice product is
    exact, so the split product gives the same floats as the dense one."""
    if min(A.shape + B.shape) < 64:
        return np.matmul
    a, b = _SplitOperand(A), _SplitOperand(B.T)
    if min(a.work, b.work) > STRUCTURED_MAX_SHARE:
        return np.matmul
    if a.work <= b.work:
        return a.matmul
    return lambda X, Y: b.matmul(Y.T, X.T).T


def _accumulate(acc, t, level):
    """``acc[level:] += t`` in place (``t``'s entries exact): error-free sums into every
    component but the last, which takes the rest rounded; by blocks of rows, as
    :func:`mf_renormalise`."""
    rows = max(1, RENORMALISE_BLOCK // max(t.shape[1], 1))
    for r in range(0, t.shape[0], rows):
        tb = t[r:r + rows]
        for a in acc[level:-1]:
            ab = a[r:r + rows]
            s, tb = two_sum(ab, tb)
            ab[...] = s
        acc[-1][r:r + rows] += tb


def mf_matmul(x, y, terms=2):
    """``x @ y`` for multi-floats or float arrays, as a ``terms``-term multi-float.

    Component pairs (i, j) contribute at relative size eps**(i + j); each is formed
    error-free to the ``terms - i - j`` components it needs.

    ``x^2 - 1 - 2^-39 = 2^-80`` for ``x = 1 + 2^-40``, which double rounds to 0:

    >>> import numpy as np
    >>> x = 1 + 2.0 ** -40
    >>> A = np.array([[x, 1 + 2.0 ** -39]]); B = np.array([[x], [-1.0]])
    >>> float((A @ B)[0, 0]), float(mf_to_float(mf_matmul(A, B))[0, 0]) == 2.0 ** -80
    (0.0, True)
    """
    xs, ys = multifloat(x, terms), multifloat(y, terms)
    parts = []
    for i in range(terms):
        for j in range(terms - i):
            if np.any(xs[i]) and np.any(ys[j]):
                parts.extend(_exact_product(xs[i], ys[j], terms - i - j))
    if not parts:
        return multifloat(np.zeros((xs[0].shape[0], ys[0].shape[1])), terms)
    return mf_renormalise(parts, terms)


def mf_solve_refined(X, C, *, terms=2, steps=8, tol=None):
    """Solve ``X Y = C`` (X a multi-float, C floats or multi-float) columnwise to ``terms`` accuracy.

    Rump's preconditioner makes this work beyond cond(X) ~ 1/eps: ``Y0 = inv(X_0)``
    is inaccurate, but ``S = X Y0`` (formed in multi-float) has condition
    ~ eps cond(X), so ``Z = Y0 inv(fl(S))`` (kept as a multi-float) satisfies
    ||I - X Z|| << 1 while eps cond(S) < 1, i.e. cond(X) up to ~1e30; the pass is
    repeated on X Z while ||fl(X Z) - I|| > 1e-8, for larger cond(X). Iterative
    refinement ``Y <- Y + Z (C - X Y)`` with the residual in multi-float then
    converges at that rate; each column's error ends near
    ||X^{-1}|| * u * max|X| * max|y| for that column, i.e. relative to its own size.

    Returns
    -------
    Y : multi-float
    history : list of float
        Max over entries of the residual ``|C - X Y|`` relative to ``|X| |Y|``
        after each step.
    """
    Xs = multifloat(X, terms)
    C = multifloat(C, terms)
    X0 = Xs[0]
    try:
        Y0 = np.linalg.inv(X0)
    except np.linalg.LinAlgError:
        # X_0 singular in double: any nearby inverse serves as Rump's first factor
        Y0 = np.linalg.inv(X0 + np.finfo(float).eps * np.linalg.norm(X0, 1) * np.eye(X0.shape[0]))
    # Z stays a multi-float: rounded to double it is off by eps |Z| ~ eps ||X^-1||, which
    # for cond(X) > 1/eps is no preconditioner at all. Each pass Z <- Z inv(fl(X Z)) cuts
    # cond(X Z) by ~eps (Rump 2009), so cond(X) ~ 1e30 needs a second pass.
    Z, eye = multifloat(Y0, terms), np.eye(X0.shape[0])
    for _ in range(PRECONDITIONER_PASSES):
        S = mf_to_float(mf_matmul(Xs, Z, terms))
        if np.linalg.norm(S - eye, 1) <= 1e-8:
            break
        Z = mf_matmul(Z, np.linalg.inv(S), terms)
    Y = mf_matmul(Z, C, terms)
    hist, best = [], None
    absX = np.abs(X0)
    for _ in range(steps):
        Rm = mf_add(C, mf_neg(mf_matmul(Xs, Y, terms)), terms)
        scale = absX @ np.abs(Y[0]) + np.abs(C[0])
        hist.append(float(np.max(np.abs(Rm[0]) / np.where(scale > 0, scale, 1.0))))
        if best is None or hist[-1] < best[1]:
            best = (Y, hist[-1])
        if tol is not None and hist[-1] <= tol:
            break
        if len(hist) > 1 and hist[-1] >= hist[-2]:
            break   # rounding level of this precision reached
        Y = mf_add(Y, mf_matmul(Z, Rm, terms), terms)
    return best[0], hist
