"""Positive definiteness of a symmetric matrix proven from its blocks, and the bounded
three-term products and sums that form such matrices.

A matrix X = [[A, B], [B^T, F]] whose leading block A of order N carries a margin far below
||X|| (the slow block of the observer's error dynamics in the coordinates of its slow-fast
split, or the consensus block in the consensus basis) cannot be decided at the full order in
double: the Cholesky test's rounding level is that of ||X||. :func:`split_definite` decides F
at its own order and the Schur complement of F at order N instead, each formed in three-term
multi-float within a bound, so the level that decides the slow margin is that of an N x N
matrix.
"""

import dataclasses
import math

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.multifloat import (mf_add, mf_matmul, mf_neg, mf_renormalise, mf_to_float, mf_transpose,
                            multifloat, two_prod, two_sum)
from ocp.rounding import UNDERFLOW_BOUND, UNIT_ROUNDOFF as U, MULTIFLOAT_REL

from .definite import Verdict, definite_verdict, higher_precision

__all__ = ["split_definite", "bounded_product", "bounded_sum", "abs_sum", "times_abs",
           "upper_mirrored", "renormalised_sum", "kron_trailing", "kron_trailing_product"]


def abs_sum(x):
    """|x| of a float array, or the sum of a multi-float's parts' magnitudes."""
    return sum(np.abs(p) for p in x) if isinstance(x, tuple) else np.abs(x)


def bounded_product(A, B):
    """A @ B in three-term multi-float (float arrays or multi-floats) and the bound on its
    truncation and renormalisation (entrywise)."""
    P = mf_matmul(A, B, 3)
    a, b = abs_sum(A), abs_sum(B)
    inner = a.shape[1]
    trunc = (MULTIFLOAT_REL * inner * a.max(axis=1, keepdims=True) * b.max(axis=0, keepdims=True)
             + MULTIFLOAT_REL * np.abs(P[0]))
    return P, trunc * (1 + 8 * U)


def bounded_sum(x, y, ex, ey):
    """x + y renormalised to three terms, with the inputs' bounds and the renormalisation's."""
    s = mf_add(x, y, 3)
    return s, (ex + ey + MULTIFLOAT_REL * (np.abs(x[0]) + np.abs(y[0]))) * (1 + 8 * U)


def renormalised_sum(terms):
    """The exact sum of the float arrays ``terms`` as a three-term multi-float, and the
    entrywise bound on what the renormalisation drops: below 2^-130 of the terms'
    magnitudes (:data:`ocp.rounding.MULTIFLOAT_REL`)."""
    terms = list(terms)
    return mf_renormalise(terms, 3), MULTIFLOAT_REL * sum(np.abs(t) for t in terms)


def upper_mirrored(a):
    """The upper triangle of ``a`` mirrored: exactly symmetric. For the parts of a
    multi-float of a symmetric exact matrix, and for their entrywise bound, it is still an
    enclosure: entry (j, i) of the result is entry (i, j) of the input, which encloses the
    same exact value."""
    return np.triu(a) + np.triu(a, 1).T


def _mirrored(parts, E):
    """A multi-float and its entrywise bound, each by :func:`upper_mirrored`."""
    return tuple(upper_mirrored(p) for p in parts), upper_mirrored(E)


def times_abs(E, M):
    """An upper bound on E |M| (E >= 0 entrywise), past its rounding."""
    return (E @ np.abs(M)) * (1 + (E.shape[1] + 8) * U)


def kron_trailing(X, N):
    """(A, B) when X's trailing block (past its first N rows and columns) consists of q >= 2
    block rows of N x N blocks, A on the diagonal and B off it: I (x) (A - B) + 1 1^T (x) B
    (the fast block beta (I - 1 1^T / m) (x) Z of the split's Lyapunov matrix, as rounded),
    else None."""
    n = X.shape[0]
    if N is None or n % N or n // N < 3:
        return None
    q = n // N - 1
    A, B = X[N:2 * N, N:2 * N], X[N:2 * N, 2 * N:3 * N]
    F = np.tile(B, (q, q))
    for i in range(q):
        F[i * N:(i + 1) * N, i * N:(i + 1) * N] = A
    return (A, B) if np.array_equal(X[N:, N:], F) else None


def kron_trailing_product(X, A, B, Wp, N):
    """X W in three-term multi-float and its entrywise bound for the exact sum W of the
    parts ``Wp``, X's trailing block I (x) (A - B) + 1 1^T (x) B (:func:`kron_trailing`):
    block row i of that block times W's trailing rows is A W_i - B W_i + B S, S the sum of
    W's trailing block rows W_j, taken exactly to three terms. Each product has N inner
    terms or N rows, so the whole costs about n / N times less than the dense one."""
    n = X.shape[0]
    q = n // N - 1
    W = tuple(Wp)

    def rows(lo, hi):
        return tuple(p[lo:hi] for p in W)
    top, e_top = bounded_product(X[:N], W)
    lead, e_lead = bounded_product(X[N:, :N], rows(0, N))
    S, e_S = renormalised_sum(p[N + j * N:N + (j + 1) * N] for p in W for j in range(q))
    e_S = e_S + UNDERFLOW_BOUND
    BS, e_bs = bounded_product(B, S)
    e_bs = e_bs + times_abs(np.abs(B), e_S)      # S's truncation through B
    AB = np.vstack([A, B])
    cols = W[0].shape[1]
    out = [np.zeros((n, cols)) for _ in range(3)]
    bound = np.zeros((n, cols))
    for k in range(3):
        out[k][:N] = top[k]
    bound[:N] = e_top
    for i in range(q):
        r = slice(N + i * N, N + (i + 1) * N)
        P, e_p = bounded_product(AB, rows(r.start, r.stop))
        li = tuple(p[i * N:(i + 1) * N] for p in lead)
        R, e_r = renormalised_sum([*(p[:N] for p in P), *(-p[N:] for p in P), *BS, *li])
        for k in range(3):
            out[k][r] = R[k]
        bound[r] = ((e_p[:N] + e_p[N:] + e_bs + e_lead[i * N:(i + 1) * N] + e_r)
                    * (1 + 8 * U) + UNDERFLOW_BOUND)
    bound[:N] = (bound[:N] + UNDERFLOW_BOUND) * (1 + 8 * U)
    return tuple(out), bound


def _frobenius_up(E):
    return float(np.linalg.norm(E, "fro")) * (1 + (E.size + 8) * U)


def _block_jacobi(Ff, k):
    """blockdiag(R_1^{-1}, ..., R_q^{-1}) with R_i^T R_i (Cholesky, in double) the i-th
    diagonal block of order k of Ff: the basis in which those blocks are ~I. None where a
    block's Cholesky factor fails."""
    out = []
    for i in range(Ff.shape[0] // k):
        b = slice(i * k, (i + 1) * k)
        try:
            R = sla.cholesky((Ff[b, b] + Ff[b, b].T) / 2)
        except np.linalg.LinAlgError:
            return None
        out.append(sla.solve_triangular(R, np.eye(k)))
    return out


def _block_congruence(parts, E, N, D):
    """C^T X C for C = blockdiag(I_N, D_1, ..., D_q) (float blocks), X the three-term
    multi-float ``parts`` within the entrywise bound E of the exact one: C^T X C in three-term
    multi-float and its bound (truncations, and E carried through |C|), mirrored."""
    k = D[0].shape[0]
    cols = [slice(N + i * k, N + (i + 1) * k) for i in range(len(D))]
    P = [p.copy() for p in parts]
    e1 = E.copy()
    for c, Di in zip(cols, D):
        prod, trunc = bounded_product(tuple(p[:, c] for p in parts), Di)
        for p, q in zip(P, prod):
            p[:, c] = q
        e1[:, c] = trunc + times_abs(E[:, c], Di)
    out = [p.copy() for p in P]
    e2 = e1.copy()
    for r, Di in zip(cols, D):
        prod, trunc = bounded_product(Di.T, tuple(p[r, :] for p in P))
        for o, q in zip(out, prod):
            o[r, :] = q
        e2[r, :] = trunc + times_abs(e1[r, :].T, Di).T
    return _mirrored(tuple(out), e2)


def split_definite(X, N, X_error=None, escalate=True, fast_block=None):
    """Whether X = [[A, B], [B^T, F]] > 0, proven for the exact symmetric X_true within
    ``X_error`` of X, from its blocks: A of order N, F of the rest.

    With any float G ~ F^{-1} B^T and T = [[I, 0], [-G, I]] (unit triangular),

        T^T X T = [[S, R^T], [R, F]],   R = B^T - F G,   S = A - B G - G^T R,

    exactly. Where F >= f I, S >= s I and s f > ||R||_2^2, T^T X T > 0, so X > 0. F is
    decided by :func:`~lmi.proofs.definite.definite_verdict` at its own order, S at order N,
    formed in three-term multi-float within its truncation and input bounds (which, with
    ||R||_2^2 / f, are S's formation error). So the rounding level that decides is that of
    S's norm at order N, not that of ||X|| at the full order. In the split's coordinates X
    is block-dominant this way: F is the fast block's large, well-conditioned weight, and
    the slow block's margin, which a full-order test cannot see, lies in S.

    Parameters
    ----------
    X : (n, n) array, exactly symmetric, or a tuple of them (their exact sum)
    N : int
        The order of the leading block A, 0 < N < n.
    X_error : (n, n) array, optional
        An entrywise bound on |X_true - X| (X_true symmetric); None: X itself.
    escalate : bool
        Passed to :func:`~lmi.proofs.definite.definite_verdict`.
    fast_block : int, optional
        Where F consists of q x q blocks of this order k: X is first taken to C^T X C with
        C = blockdiag(I_N, R_1^{-1}, ..., R_q^{-1}), R_i^T R_i the i-th diagonal block of F
        (block Jacobi, in double: C only chooses the basis), formed in three-term multi-float
        within its bounds. C^T X C > 0 proves X > 0 (it makes C nonsingular). The diagonal
        scaling of the Cholesky test leaves F's condition spread across its diagonal blocks;
        block Jacobi removes it to within a factor q of the best block-diagonal basis
        (Demmel, SIAM J. Numer. Anal. 20 (1983) 599-610). With k = N, a float X without
        ``X_error`` whose F is I (x) (A_f - B_f) + 1 1^T (x) B_f (:func:`kron_trailing`, the
        split's fast block as rounded) is decided from F's two blocks instead, at order N,
        and its products are formed through that structure (:func:`_kron_definite`).

    Returns
    -------
    Verdict
        Its margin is a proven lower bound on lambda_min(X_true): with C, divided by
        ||C||_2^2 <= max(1, max_i ||R_i^{-1}||_F^2), and otherwise
        lambda_min(T^T X T) / ||T||_2^2 with lambda_min(T^T X T) >= (s f - r^2) /
        ((s + f) / 2 + sqrt(((s - f) / 2)^2 + r^2)), r >= ||R||_2, ||T||_2 <= 1 + ||G||_F
        (0 where rounding hides it). A failing block's detail names it. F failing proves X
        fails (a principal block). S failing proves it only where S's witness v has
        v^T S v < 0 itself, not just below the shift ||R||^2 / f: x = T [v; 0] then has
        x^T X x = v^T S v. Otherwise X is undecided.

    Examples
    --------
    >>> import numpy as np
    >>> X = np.array([[1.0, 0.5, 0.0], [0.5, 1.0, 0.25], [0.0, 0.25, 1.0]])
    >>> v = split_definite(X, 1)
    >>> v.holds, bool(0 < v.margin < np.linalg.eigvalsh(X).min())
    (True, True)
    """
    t0 = clock.now()
    kron = (kron_trailing(X, N) if fast_block == N and X_error is None
            and isinstance(X, np.ndarray) else None)
    if kron is not None:
        return _kron_definite(X, N, *kron, escalate, t0)
    parts = multifloat(X, 3, renormalise=isinstance(X, tuple))
    E = np.zeros_like(parts[0]) if X_error is None else np.asarray(X_error, dtype=float)
    if isinstance(X, tuple):
        # what the renormalisation to three terms drops lies below their last one's ulp
        E = (E + MULTIFLOAT_REL * np.abs(parts[0]) + UNDERFLOW_BOUND) * (1 + 4 * U)
    parts, E = _mirrored(parts, E)
    c_norm2 = 1.0
    D = None if fast_block is None else _block_jacobi(mf_to_float(parts)[N:, N:], fast_block)
    if D is not None:
        parts, E = _block_congruence(parts, E, N, D)
        c_norm2 = max(1.0, max(_frobenius_up(Di) for Di in D)) ** 2 * (1 + 4 * U)

    def block(rows, cols):
        return tuple(p[rows, cols] for p in parts), E[rows, cols]
    top, rest = slice(None, N), slice(N, None)
    (A, E_A), (B, E_B), (F, E_F) = block(top, top), block(top, rest), block(rest, rest)
    Ff = mf_to_float(F)
    vF = definite_verdict(Ff, formation_error=_frobenius_up(E_F), parts=list(F),
                          escalate=escalate)
    basis = "" if D is None else f" in the block-Jacobi basis of order {fast_block}"
    if vF.holds is not True:
        return dataclasses.replace(vF, margin=vF.margin / c_norm2 * (1 - 4 * U),
                                   detail=f"F{basis}: {vF.detail or 'fails'}",
                                   seconds=clock.now() - t0)
    try:
        G = sla.cho_solve(sla.cho_factor(Ff), mf_to_float(B).T)
    except np.linalg.LinAlgError:
        return Verdict(None, vF.precision, vF.margin, vF.level, clock.now() - t0,
                       "F's Cholesky factor failed in double")
    FG, e_fg = bounded_product(F, G)
    e_fg = e_fg + times_abs(E_F, G)
    BG, e_bg = bounded_product(B, G)
    return _schur_verdict(A, E_A, B, E_B, G, FG, e_fg, BG, e_bg, vF, c_norm2, F[0].shape[0],
                          basis, N, escalate, t0)


def _kron_definite(X, N, A_f, B_f, escalate, t0):
    """:func:`split_definite` for the float X whose fast block F = I (x) (A_f - B_f) +
    1 1^T (x) B_f (:func:`kron_trailing`, q block rows): with P = I - 1 1^T / q,
    F = P (x) D + (1 1^T / q) (x) E for D = A_f - B_f and E = A_f + (q - 1) B_f, so
    lambda_min(F) = min(lambda_min(D), lambda_min(E)), each decided at order N from its
    error-free parts; F G and X's leading block rows times G through the structure."""
    n = X.shape[0]
    q = n // N - 1
    Dp = two_sum(A_f, -B_f)                        # exact
    Ep, e_E = renormalised_sum([A_f, *two_prod(float(q - 1), B_f)])    # exact terms
    e_E = _frobenius_up(e_E + UNDERFLOW_BOUND)
    vD = definite_verdict(mf_to_float(Dp), parts=list(Dp), escalate=escalate)
    vE = definite_verdict(mf_to_float(Ep), formation_error=e_E, parts=list(Ep),
                          escalate=escalate)
    # a block proven to fail proves F fails; else an undecided one leaves F undecided
    vF = min(vD, vE, key=lambda v: ({False: 0, None: 1, True: 2}[v.holds], v.margin))
    if vF.holds is not True:
        which = "A - B" if vF is vD else f"A + {q - 1} B"
        return dataclasses.replace(vF, detail=f"F's block {which}: {vF.detail or 'fails'}",
                                   seconds=clock.now() - t0)
    vF = dataclasses.replace(vF, precision=higher_precision(vD.precision, vE.precision),
                             level=max(vD.level, vE.level))
    try:
        G = sla.cho_solve(sla.cho_factor(X[N:, N:]), X[:N, N:].T)
    except np.linalg.LinAlgError:
        return Verdict(None, vF.precision, vF.margin, vF.level, clock.now() - t0,
                       "F's Cholesky factor failed in double")
    # X [0; G]: its leading rows are B G, its trailing rows F G (X_sf^T times 0)
    P, e_p = kron_trailing_product(X, A_f, B_f, (np.vstack([np.zeros((N, N)), G]),), N)
    top, rest = slice(None, N), slice(N, None)
    return _schur_verdict((X[top, top],), 0.0, (X[top, rest],), 0.0, G,
                          tuple(p[rest] for p in P), e_p[rest], tuple(p[top] for p in P),
                          e_p[top], vF, 1.0, n - N, f" with F of two blocks of order {N}", N,
                          escalate, t0)


def _schur_verdict(A, E_A, B, E_B, G, FG, e_fg, BG, e_bg, vF, c_norm2, fast_order, basis, N,
                   escalate, t0):
    """The rest of :func:`split_definite` once F (of order ``fast_order``) is decided
    (``vF``) and F G, B G are formed within their bounds: R = B^T - F G and
    S = A - B G - G^T R, S decided at order N; ``basis`` says in which basis F was."""
    # R = B^T - F G and S = A - B G - G^T R, each within its input and truncation bounds
    R, e_r = bounded_sum(mf_transpose(B), mf_neg(FG), np.transpose(E_B) + 0.0, e_fg)
    r = _frobenius_up(np.abs(mf_to_float(R)) + e_r)
    GR, e_gr = bounded_product(G.T, R)
    e_bg = e_bg + (times_abs(E_B, G) if np.ndim(E_B) else 0.0)
    S, e_s = bounded_sum(A, mf_neg(BG), E_A, e_bg)
    S, e_s = bounded_sum(S, mf_neg(GR), e_s, e_gr + times_abs(e_r.T, G).T)
    S, e_s = _mirrored(S, e_s)                  # S_true is symmetric
    f = vF.margin
    shift = r * r / f * (1 + 4 * U)
    Sf = mf_to_float(S)
    vS = definite_verdict(Sf, formation_error=_frobenius_up(e_s) + shift, parts=list(S),
                          escalate=escalate)
    precision = higher_precision(vF.precision, vS.precision)
    level = max(vF.level, vS.level)
    t_norm = 1.0 + _frobenius_up(G)
    if vS.holds is not True:
        # v^T S v <= (margin + shift) |v|^2 for S's witness v; x = T [v; 0] has x^T X x =
        # v^T S v and |x| <= ||T|| |v|, so X fails only where that bound is negative
        bound = vS.margin + shift * (1 + 4 * U) if vS.holds is False else 0.0
        fails = bound < 0
        margin = bound / (t_norm * t_norm) if fails else vS.margin
        return Verdict(False if fails else None, precision, margin / c_norm2 * (1 - 8 * U),
                       level, clock.now() - t0, f"S (order {N}){basis}: {vS.detail or 'fails'}")
    s_lo = vS.margin + shift * (1 - 4 * U)    # lambda_min(S) >= margin + shift
    num = s_lo * f * (1 - 4 * U) - r * r * (1 + 4 * U)
    den = ((s_lo + f) / 2 + math.sqrt(((s_lo - f) / 2) ** 2 + r * r)) * (1 + 8 * U)
    margin = max(num / den / (t_norm * t_norm) / c_norm2 * (1 - 12 * U), 0.0)
    return Verdict(True, precision, margin, level, clock.now() - t0,
                   f"by blocks: F (order {fast_order}) and S (order {N}){basis}")


