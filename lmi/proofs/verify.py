"""Lyapunov and inertia verdicts that are proofs about the floating-point numbers given.

:func:`lyapunov_verdict` decides whether X > 0 and W^T X + X W < 0 for float arrays W, X,
the products' rounding included; :func:`inertia_verdict` whether W has an eigenvalue in the
right half-plane. Each forms its matrix in double with a bound, then error-free in
multi-float, and decides it by the stages of :mod:`lmi.proofs.definite` (double,
double-double, a congruence, ball arithmetic), the cheapest first. The definiteness verdict itself
(:func:`~lmi.proofs.definite.definite_verdict`, :class:`~lmi.proofs.definite.Verdict`) is
re-exported here.
"""

import dataclasses
import functools

import numpy as np

from ocp import clock
from ocp.errors import InputError
from ocp.multifloat import mf_matmul, multifloat, two_sum
from ocp.rounding import (ETA, MULTIFLOAT_REL, SAFE_EXPONENT, UNDERFLOW_BOUND, UNIT_ROUNDOFF as U,
                          gamma, power_of_two_scaling, round_up, scale_exactly)

from .by_blocks import kron_trailing, kron_trailing_product, renormalised_sum, split_definite
from .definite import (BALL_MAX_DIM, CONGRUENCE, CONGRUENCE_MAX_DIM, PRECISIONS,
                       Verdict, as_parts, congruence_stage, definite_verdict, error_bound,
                       higher_precision, mf_product, mf_sum, ball_stage, negative_witness,
                       norm2_bound, offset_error_bound, quadratic_form, scaled_stage, unscaled)

__all__ = ["Verdict", "definite_verdict", "lyapunov_verdict", "inertia_verdict", "norm2_bound",
           "error_bound", "consensus_definite", "mf_xw", "BALL_MAX_DIM", "CONGRUENCE_MAX_DIM"]


def _lyapunov_inputs(W, X, offset, basis):
    """W and X as tuples of parts (exact sums), the offset C and the basis factor S_m as
    float arrays, checked (InputError names what is wrong)."""
    Wp, Xp = as_parts(W), as_parts(X)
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
    each sum, and what underflow adds)."""
    n = W.shape[0]
    P = X @ W
    M = C - (P + P.T)
    S = np.abs(X) @ np.abs(W)
    return M, (gamma(n) * (S + S.T) + 2 * U * (np.abs(M) + np.abs(C))
               + UNDERFLOW_BOUND) * (1 + 8 * U)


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
    S, trunc = renormalised_sum(W[k * N:(k + 1) * N] for k in range(m))
    P = mf_matmul(Y, S, 3)
    Sa = np.abs(S[0])
    b = (MULTIFLOAT_REL * N * np.abs(Y).max(axis=1, keepdims=True) * Sa.max(axis=0, keepdims=True)
         * 1.01 + np.abs(Y) @ trunc + UNDERFLOW_BOUND) * (1 + (N + 8) * U)
    return tuple(np.tile(p, (m, 1)) for p in P), np.tile(b, (m, 1))


def mf_xw(Xp, Wp, N=None):
    """X W in multi-float (three terms per part of X) and its entrywise error bound: block
    row by block row for a part that is block diagonal with N x N blocks (m times fewer
    operations), from the sum of W's block rows for a part 1 1^T (x) Y, and by
    :func:`lmi.proofs.by_blocks.kron_trailing_product` for a part whose trailing block is a
    Kronecker sum (the split's Lyapunov matrix, N its slow block's order). W's further
    parts (below u |W| in a normalised multi-float) are multiplied in double, with
    gamma_n |X| |W_k| as their bound, except in that last product."""
    W = Wp[0]
    comps, bound = [], 0.0
    for X in Xp:
        blocks = _block_rows(X, N)
        Y = None if blocks is not None else _repeated_block(X, N)
        kron = None if blocks is not None or Y is not None else kron_trailing(X, N)
        if kron is not None:     # W's further parts enter its products error-free too
            P, b = kron_trailing_product(X, *kron, Wp, N)
            comps.extend(P)
            bound = bound + b
            continue
        for Wk in Wp[1:]:
            comps.append(X @ Wk)
            bound = bound + gamma(W.shape[0]) * (np.abs(X) @ np.abs(Wk)) * (1 + 8 * U)
        if Y is not None:
            P, b = _repeated_product(Y, W)
        elif blocks is None:
            P, b = mf_product(X, W)
        else:
            rows = [mf_product(T, W[j * N:(j + 1) * N]) for j, T in enumerate(blocks)]
            P = tuple(np.vstack([r[0][k] for r in rows]) for k in range(3))
            b = np.vstack([r[1] for r in rows])
        comps.extend(P)
        bound = bound + b
    return tuple(comps), bound


def _formed_exactly(W, Xp, C, E_C=None, basis=None, lead=None):
    """(parts, M, E_parts, E): the exact matrix C - (X W + W^T X), or in the basis
    S = S_m (x) I the matrix C - S^T (X W + W^T X) S (C then given in that basis), as
    multi-float parts whose sum is within E_parts (entrywise) of it; M is that sum rounded
    to double, within E. C is an array or a list of them (their exact sum). ``lead``: the
    order of X's leading block, whose trailing Kronecker structure the product may use."""
    n = W[0].shape[0]
    N = lead if basis is None else n // basis.shape[0]
    Pm, Pb = mf_xw(Xp, W, N)
    if basis is not None:
        Pm, Pb = _congruence(basis, Pm, Pb)
    parts = list(C) if isinstance(C, list) else [C]
    for p in Pm:
        parts.extend(two_sum(-p, -p.T))
    M = mf_sum(parts)        # symmetric: every part is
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
             + rows @ bound.reshape(m, N * n) + UNDERFLOW_BOUND) * (1 + (m + 8) * U)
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
    y, yb = mf_product(W[0], v[:, None])
    for Wk in W[1:]:      # below u |W| each: the sum of the three-term product and W_k v
        y2, yb2 = mf_product(Wk, v[:, None])
        y = multifloat(y + y2, 3)
        yb = yb + yb2 + 2.0 ** -150 * np.abs(y[0])
    z, zb = mf_product(X, v[:, None])
    q = mf_matmul(tuple(c.T for c in z), y, 3)
    ya, za = np.abs(mf_sum(list(y)))[:, 0], np.abs(mf_sum(list(z)))[:, 0]
    ey, ez = yb[:, 0], zb[:, 0]
    err = 2 * (float(za @ ey) + float(ya @ ez) + float(ey @ ez)
               + MULTIFLOAT_REL * n * float(za.max()) * float(ya.max()) * (1 + 4 * U)
               + UNDERFLOW_BOUND)
    qc, qc_err = quadratic_form(C, v) if has_offset else (0.0, 0.0)
    return qc - 2 * float(mf_sum(list(q))[0, 0]), round_up(err, n + 8) + qc_err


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
    return _all_hold([definite_verdict(T, escalate=escalate) for T in blocks])


def _all_hold(vs):
    """The verdict that every one of ``vs`` holds: the weakest of them where one does not,
    else True at the highest precision, the least margin and the largest level."""
    worst = min(vs, key=lambda v: (v.holds is True, v.holds is None, v.margin))
    if worst.holds is not True:
        return worst
    return Verdict(True, max((v.precision for v in vs), key=PRECISIONS.index),
                   min(v.margin for v in vs), max(v.level for v in vs),
                   sum(v.seconds for v in vs))


def consensus_definite(Z, Y, m):
    """Whether X = I_m (x) Z + 1 1^T (x) Y > 0, proven for the float Z and Y, at the order of
    Z.

    With P = 1 1^T / m, X = P (x) (Z + m Y) + (I - P) (x) Z, and the two terms act on
    orthogonal invariant subspaces: X's eigenvalues are those of Z + m Y and of Z. Both are
    decided by :func:`~lmi.proofs.definite.definite_verdict`, Z + m Y as the exact sum of Z
    and fl(m Y) within the rounding of m Y. At order N instead of m N, the rounding level is
    that of the smaller block's own norm: the consensus block Z + m Y of a large coupling can
    lie far below ||Z|| and still be decided.

    Parameters
    ----------
    Z, Y : (N, N) arrays, exactly symmetric
    m : int
        The number of blocks, at least 1.

    Returns
    -------
    Verdict
        That both blocks are > 0 (a failing one's ``detail`` names it).

    Raises
    ------
    InputError
        Z and Y not square, symmetric and of one size; m not a positive integer.

    Examples
    --------
    >>> import numpy as np
    >>> Z, Y = np.eye(2), np.full((2, 2), -0.1)
    >>> v = consensus_definite(Z, Y, 3)
    >>> X = np.kron(np.eye(3), Z) + np.kron(np.ones((3, 3)), Y)
    >>> v.holds, bool(np.linalg.eigvalsh(X).min() > v.margin > 0)
    (True, True)
    """
    Z, Y = np.asarray(Z, dtype=float), np.asarray(Y, dtype=float)
    if (Z.ndim != 2 or Z.shape != Y.shape or Z.shape[0] != Z.shape[1]
            or not np.array_equal(Z, Z.T) or not np.array_equal(Y, Y.T)):
        raise InputError("consensus_definite needs exactly symmetric square Z and Y of one size")
    if not (isinstance(m, (int, np.integer)) and m >= 1):
        raise InputError(f"consensus_definite needs a positive integer m, got {m!r}")
    mY = float(m) * Y                                # exactly symmetric: one rounding each
    e = round_up(np.linalg.norm(U * np.abs(mY), "fro") * (1 + 2 * U))
    vs = [definite_verdict(Z), definite_verdict(Z + mY, formation_error=e, parts=[Z, mY])]
    return _all_hold([dataclasses.replace(v, detail=f"{name}: {v.detail or 'holds'}")
                      for v, name in zip(vs, ("Z", "Z + m Y"))])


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


def _in_basis(F, Sm):
    """An entrywise bound F in the basis S = S_m (x) I: |S|^T F |S|, enlarged past the
    rounding of its sums of non-negative terms (None for None)."""
    if F is None or Sm is None:
        return F
    n = F.shape[0]
    S = np.kron(np.abs(Sm), np.eye(n // Sm.shape[0]))
    return (S.T @ F @ S) * (1 + 2 * gamma(2 * n)) + UNDERFLOW_BOUND


def _add_bounds(*bounds):
    """The sum of the entrywise bounds given (None for none), enlarged past its rounding."""
    given = [b for b in bounds if b is not None]
    if not given:
        return None
    return given[0] if len(given) == 1 else sum(given) * (1 + 4 * len(given) * U)


def _offset_tail(parts):
    """(C, (tail, bound)) of an offset given as the exact sum of ``parts``: C its leading
    term of three, the other two kept for the multi-float formation, and an entrywise bound
    on |C_true - C| (those two, and what the renormalisation drops)."""
    c = multifloat(tuple(np.asarray(p, dtype=float) for p in parts), 3, renormalise=True)
    bound = (np.abs(c[1]) + np.abs(c[2]) + MULTIFLOAT_REL * np.abs(c[0])
             + UNDERFLOW_BOUND) * (1 + 4 * U)
    return c[0], (list(c[1:]), bound)


def _with_bound(offset_error, E):
    """An offset error (a 2-norm bound or an entrywise one) with the entrywise bound E
    added: entrywise where it is, else through ||E||_F >= ||E||_2."""
    if np.ndim(offset_error) == 0:
        return float(offset_error) + round_up(np.linalg.norm(E, "fro"), E.size)
    return (np.asarray(offset_error, dtype=float) + E) * (1 + 2 * U)


def lyapunov_verdict(W, X, offset=None, offset_error=0.0, W_error=None, *, basis=None,
                     escalate=True, extended=True, x_verdict=None, leading_block=None,
                     in_double=True):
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
    offset : (n, n) array, exactly symmetric, or a tuple of them, optional
        A term C of the inequality known apart from W (W^T X + X W - C < 0); for the
        observer, X W(chi) = X W(0) - chi (L_1 (x) I) exactly when X = blkdiag(T_j), so the
        coupling enters as C = 2 chi (L_1 (x) I) without the rounding of any T_j^{-1}.
        With a ``basis``, C is given in it: S^T C S. A tuple is the exact sum of its parts
        (a multi-float): the products' multi-float formation takes it whole, and the double
        stages its rounding with the rest as an error.
    offset_error : float or (n, n) array
        A bound on ||C_true - C||_2, or an entrywise bound on |C_true - C|.
    W_error : (n, n) array, optional
        An entrywise bound on |W_true - W| (the rounding that formed W from its data); the
        verdict then holds for every W_true within it. With a ``basis`` it is carried into
        the basis as |S|^T (|X| W_error + W_error^T |X|) |S|.
    basis : (m, m) array, optional
        An integer unit lower-triangular S_m: the inequality is tested as
        S^T (C - W^T X - X W) S > 0 with S = S_m (x) I_{n/m} (nonsingular, so equivalently),
        formed error-free. Only True or None is returned then.
    escalate : bool
        Try ball arithmetic where double and multi-float formation cannot decide.
    extended : bool
        Form the products in multi-float where the double stage does not prove the
        inequality (for X a float array without a basis); with False such a verdict is
        undecided ("double"): for a caller with a cheaper second candidate.
    x_verdict : Verdict, optional
        A proven verdict on X_true > 0 for this same X (its parts' exact sum), e.g.
        :func:`definite_verdict` for a caller that tests one X against several W, or
        :func:`consensus_definite` from X's structure: X > 0 is then not decided again.
    leading_block : int, optional
        The order N of a leading block whose margin lies far below the rest's norm (the
        slow block in the split's coordinates), with the rest in blocks of that order: past
        :data:`CONGRUENCE_MAX_DIM` the multi-float inequality is then decided by blocks
        (:func:`lmi.proofs.by_blocks.split_definite`). With a ``basis`` (and ``escalate``)
        the consensus block leads by default.
    in_double : bool
        False: the inequality goes straight to its multi-float formation, for a caller whose
        own route in double has already failed on it.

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
    tail = None
    if isinstance(offset, tuple):
        offset, tail = _offset_tail(offset)
    W, Xp, C, Sm = _lyapunov_inputs(W, X, offset, basis)
    if W_error is not None:
        W_error = error_bound(W_error, "W_error", W[0].shape)
    vx = x_verdict if x_verdict is not None else _x_definite(Xp, Sm, escalate)
    if vx.holds is not True:
        return Verdict(vx.holds, vx.precision, vx.margin, vx.level, clock.now() - t0,
                       "X > 0: " + (vx.detail or "fails"))
    if tail is not None and (power_of_two_scaling(*W) or power_of_two_scaling(*Xp)):
        # the arrays are rescaled below: the tail joins the offset's error instead
        offset_error, tail = _with_bound(offset_error, tail[1]), None
    scaled = _into_safe_range(W, Xp, C, offset_error, W_error, t0)
    if isinstance(scaled, Verdict):
        return scaled
    W, Xp, C, offset_error, W_error, k, _ = scaled
    lead = leading_block or (W[0].shape[0] // Sm.shape[0] if Sm is not None and escalate
                             else None)
    v = unscaled(_inequality_verdict(W, Xp, C, offset_error, W_error, Sm, escalate, t0,
                                     _NO_X_TEST, extended, tail, lead, in_double), k)
    if v.holds is not True:
        return v
    return Verdict(True, higher_precision(v.precision, vx.precision), min(v.margin, vx.margin),
                   max(v.level, vx.level), clock.now() - t0, v.detail)


#: The verdict on X that leaves the inequality's own verdict as it is.
_NO_X_TEST = Verdict(True, "double", float("inf"), 0.0, 0.0)


def _into_safe_range(Wp, Xp, C, offset_error, W_error, t0):
    """(W, X, C, offset_error, W_error, k, b): the inequality for 2^a W, 2^b X and 2^k C
    (k = a + b), every array brought into the safe range of :mod:`ocp.rounding` so that the
    error-free products hold and what underflow adds is below UNDERFLOW_BOUND; W's and C's
    roundings by the scaling are added to their error bounds. A Verdict (undecided) where X
    or C cannot be scaled exactly enough."""
    a, b = power_of_two_scaling(*Wp), power_of_two_scaling(*Xp)
    k = a + b
    n = C.shape[0]
    if a == 0 and b == 0:
        if np.abs(C).max() > 2.0 ** (2 * SAFE_EXPONENT + 100):
            return Verdict(None, "double", float("nan"), float("inf"), clock.now() - t0,
                           "the offset lies beyond the error-free products' range")
        return Wp, Xp, C, offset_error, W_error, 0, 0
    Xs = [scale_exactly(p, b) for p in Xp]
    Cs, c_exact = scale_exactly(C, k)
    if not all(ok for _, ok in Xs) or not np.all(np.isfinite(Cs)):
        return Verdict(None, "double", float("nan"), float("inf"), clock.now() - t0,
                       "X or the offset spans more orders of magnitude than a scaling by a "
                       "power of two can bring into the proofs' range exactly")
    Ws = [scale_exactly(p, a) for p in Wp]
    w_exact = all(ok for _, ok in Ws)
    if W_error is not None or not w_exact:
        W_error = (np.zeros_like(C) if W_error is None else np.ldexp(W_error, a)) \
            + (0.0 if w_exact and a >= 0 else ETA)
    oe = np.ldexp(offset_error, k) + (0.0 if c_exact and k >= 0 else (n + 1) * ETA)
    oe = float(oe) if np.ndim(oe) == 0 else oe
    return (tuple(p for p, _ in Ws), tuple(p for p, _ in Xs), Cs, oe, W_error, k, b)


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
    scaled = _into_safe_range(W, Xp, C, 0.0, W_error, t0)
    if isinstance(scaled, Verdict):
        return scaled
    W, Xp, C, offset_error, W_error, k, b = scaled
    v = unscaled(_inequality_verdict(W, Xp, C, offset_error, W_error, None, escalate, t0,
                                     _NO_X_TEST), k)
    if v.holds is not True:
        return Verdict(None, v.precision, v.margin, v.level, clock.now() - t0,
                       "W^T X + X W < 0 not proven" + (f": {v.detail}" if v.detail else ""))
    w, V = np.linalg.eigh(Xp[0])
    neg = negative_witness(functools.partial(quadratic_form, Xp[0]), V[:, 0], 0.0)
    if neg is None:
        return Verdict(None, v.precision, v.margin, v.level, clock.now() - t0,
                       f"no vector with v^T X v < 0 proven (least eigenvalue {w[0]:.3e})")
    # X was scaled by 2^b; the bound is negative, so dividing by 2^b keeps it one
    neg = float(np.ldexp(neg, -b))
    return Verdict(True, v.precision, v.margin, v.level, clock.now() - t0,
                   f"v^T X v / v^T v <= {neg:.3e} with W^T X + X W < 0")


def _inequality_verdict(Wp, Xp, C, offset_error, W_error, Sm, escalate, t0, vx,
                        extended=True, tail=None, lead=None, in_double=True):
    """The verdict on C - (W^T X + X W) > 0 for W the exact sum of the parts ``Wp``, its
    margins combined with ``vx`` (X's own); ``tail`` (parts, bound): the offset's further
    parts, which only the multi-float formation takes, and their entrywise bound."""
    n = C.shape[0]
    E_C, w_term = offset_error_bound(offset_error, C.shape)
    # W's own error joins the offset's, carried into the basis where there is one
    E_C = _add_bounds(E_C, _in_basis(_w_bound(Xp, W_error, n), Sm))
    # what the stages that take C alone must add for its tail
    E_rounded = E_C if tail is None else _add_bounds(E_C, tail[1])
    if Sm is None and len(Xp) == 1 and in_double:
        X = Xp[0]
        M, E = _formed_in_double(Wp[0], X, C)
        # in double, W's further parts enter as a perturbation of its leading part
        rest = sum(np.abs(p) for p in Wp[1:]) * (1 + len(Wp) * U) if len(Wp) > 1 else None
        st = scaled_stage(M, _add_bounds(E, E_rounded, _w_bound(Xp, rest, n)), w_term)
        if st.margin is not None:
            return Verdict(True, higher_precision("double", vx.precision), min(st.margin, vx.margin),
                           max(st.level, vx.level), clock.now() - t0)
        # a later stage can still decide it: the congruence up to its order, the blocks above
        later = ((escalate and n <= CONGRUENCE_MAX_DIM)
                 or (bool(lead) and n > CONGRUENCE_MAX_DIM))
        early = _decided_in_double(Wp, X, C, st, _witness_term(w_term, E_rounded), later, t0)
        if early is not None:
            return early
        if not extended:
            return Verdict(None, "double", st.in_A(st.lam), st.level, clock.now() - t0,
                           "not proven in double; multi-float formation not asked for")
    return _lyapunov_extended(Wp, Xp, C, E_C, w_term, Sm, vx, escalate, t0,
                              [] if tail is None else tail[0], E_rounded, lead)


def _witness_term(w_term, E_C):
    """The 2-norm bound a witness's quadratic form carries: the scalar terms and ||E_C||_F."""
    return w_term + (0.0 if E_C is None else round_up(np.linalg.norm(E_C, "fro")))


def _decided_in_double(W, X, C, st, w_term, escalate, t0):
    """The verdict when the double stage settles it without a proof of the inequality:
    undecidable at the Cholesky's own level, or a witness that it fails; else None.
    ``escalate``: a later stage can still decide it (the congruence up to its order, or
    the blocks past it)."""
    if abs(st.lam) <= st.beta and not escalate:
        # within the Cholesky test's own level in double: a better-formed matrix cannot
        # prove it, the dimension is beyond the congruence and ball stages (or they are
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
    neg = negative_witness(functools.partial(_lyapunov_form, W, X, C, bool(np.any(C))),
                            st.witness(), w_term)
    if neg is None:
        return None
    return Verdict(False, "double-double", neg, st.level, clock.now() - t0,
                   "a vector v on which the Lyapunov inequality is proven to fail")


def _by_leading_block(parts, E_mf, w_term, N, vx, t0, escalate):
    """True where the multi-float ``parts`` (the inequality, within E_mf entrywise and w_term
    in 2-norm of the exact matrix) are proven positive definite by
    :func:`lmi.proofs.by_blocks.split_definite` with its leading block of order N (the
    consensus block in the basis S_m (x) I, the slow block in the split's coordinates): past
    the congruence stage's order, that block's margin is decided at order N. Else None."""
    v = split_definite(tuple(parts), N, E_mf, escalate=escalate, fast_block=N)
    margin = (v.margin - w_term * (1 + 4 * U)) * (1 - 4 * U)
    if v.holds is not True or margin <= 0:
        return None
    return Verdict(True, higher_precision(v.precision, vx.precision), min(margin, vx.margin),
                   max(v.level, vx.level), clock.now() - t0, v.detail)


def _lyapunov_extended(W, Xp, C, E_C, w_term, Sm, vx, escalate, t0, tail, E_rounded, lead):
    """The multi-float formation's stage, then the congruence and (small n) ball-arithmetic
    stages, or past the congruence's order the decision by blocks with the leading block of
    order ``lead``; the offset is C plus its ``tail`` parts, and E_rounded the bound for C
    alone."""
    n = C.shape[0]
    parts, M2, E_mf, E2 = _formed_exactly(W, Xp, [C, *tail], E_C, Sm, lead)
    st = scaled_stage(M2, E2, w_term)      # M2 is within u |M| of the exact matrix
    if st.margin is not None:
        return Verdict(True, higher_precision("double-double", vx.precision), min(st.margin, vx.margin),
                       max(st.level, vx.level), clock.now() - t0)
    if Sm is None and len(Xp) == 1 and st.lam < 0:
        failed = _witness_verdict(W, Xp[0], C, st, _witness_term(w_term, E_rounded), t0)
        if failed is not None:
            return failed
    level = st.level
    # a lambda_min estimate below minus twice the level fails by more than every rounding
    # the level bounds: a higher precision cannot make the inequality hold
    hopeless = st.lam < -2 * st.level * st.dmax2
    if escalate and n <= CONGRUENCE_MAX_DIM and not hopeless:
        m2, l2 = congruence_stage(parts, E_mf, w_term)
        if m2 is not None:
            return Verdict(True, higher_precision(CONGRUENCE, vx.precision), min(m2, vx.margin),
                           max(l2, vx.level), clock.now() - t0)
    if lead and n > CONGRUENCE_MAX_DIM and not hopeless:
        blocks = _by_leading_block(parts, E_mf, w_term, lead, vx, t0, escalate)
        if blocks is not None:
            return blocks
    ball_ok = escalate and n <= BALL_MAX_DIM and not hopeless
    tried = "double-double"
    if ball_ok:
        dd = np.outer(st.d, st.d)
        e = st.dmax2 * w_term + round_up(np.linalg.norm(E_mf * dd, "fro"), n + 8)
        m3, l3, tried = ball_stage([p * dd for p in parts], e, st.lam)
        if m3 is not None:
            return Verdict(True, higher_precision(tried, vx.precision),
                           min(st.in_A(m3), vx.margin),
                           max(st.in_A(l3), vx.level), clock.now() - t0)
        level = st.in_A(l3)
    where = ("below minus twice the rounding level" if hopeless else
             "within the rounding level")
    return Verdict(None, tried, st.in_A(st.lam), level, clock.now() - t0,
                   f"lambda_min estimate {st.in_A(st.lam):.3e} {where} {level:.3e}")
