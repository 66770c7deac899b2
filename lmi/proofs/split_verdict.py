"""Stability or instability of W^(chi) (eq. 26) proven in the coordinates of its slow-fast
split, where its Lyapunov matrix is well scaled.

Near the threshold a Lyapunov matrix of W^(chi) has to weigh the slow consensus mode, whose
decay rate tends to zero, against disagreement modes decaying at rate ~chi: in the original
coordinates such an X spans so many scales that no double-precision congruence separates
its inequality's least eigenvalue (:mod:`lmi.chains.bracket`). In the coordinates of the split it is
the block matrix of :func:`ocp.observer.slow_fast.split_lyapunov`. The proof therefore works
on a matrix similar to W^(chi), formed error-free up to a bound:

    W~ = m K^{-1} W^(chi) K,   K^{-1} = G (S (x) I),   G = [[I, 0], [-H, I]],

with S the integer matrix of rows 1^T and e_k^T - e_1^T (k >= 2: the coordinates are the
sum of the agents' errors and each one's difference from the first), m S^{-1} = [1, m e_k - 1]
integer too, and H any float matrix; G^{-1} = [[I, 0], [H, I]] exactly. The factor m > 0
does not change which half-plane an eigenvalue is in. As 1^T L_1 = 0 and L_1 1 = 0, the
coupling chi M enters only the disagreement block, as in the orthonormal consensus basis. W^(chi) is formed as in
:func:`lmi.proofs.formation.w_parts` (three-term multi-float within an entrywise bound of the exact
W^(chi) of the design's floats), the integer similarity error-free by
``lmi.proofs.verify.left_kron``, and the products with H in three-term multi-float, each with its
truncation bound and the input's bound carried through |G| and |G^{-1}|. H and X~ are built
from the double part of S^{-1} W S (:func:`ocp.observer.slow_fast.fast_manifold`); they only
choose the coordinates and the candidate. Then

- stable: X~ > 0 and W~^T X~ + X~ W~ < 0 (:func:`lmi.proofs.verify.lyapunov_verdict`), so
  X = K^{-T} X~ K^{-1} proves W^(chi) Hurwitz;
- unstable: W~^T X~ + X~ W~ < 0 and v^T X~ v < 0 (:func:`lmi.proofs.verify.inertia_verdict`), so
  W~, and W^(chi) with it, has an eigenvalue in the open right half-plane.

Up to the order :data:`lmi.proofs.definite.CONGRUENCE_MAX_DIM` both are decided at the full
order, where double-double congruence is affordable. Above it each definite matrix is decided
by its blocks (:func:`split_definite`): the fast block at its own order and the slow block's
Schur complement at order N, so the rounding level is that of the slow block, not that of
the whole matrix.
"""

import dataclasses
import functools
import math

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.multifloat import mf_add, mf_matmul, mf_neg, mf_to_float, mf_transpose, multifloat
from ocp.observer.slow_fast import fast_manifold, refine_fast_manifold, split_lyapunov
from ocp.rounding import UNIT_ROUNDOFF as U, MULTIFLOAT_REL
from ocp.errors import NumericalFailure, reraise_input_error

from .definite import (CONGRUENCE_MAX_DIM, Verdict, definite_verdict, higher_precision,
                       negative_witness, quadratic_form)
from .verify import left_kron, inertia_verdict, lyapunov_verdict

__all__ = ["split_verdict", "split_similarity", "split_definite", "split_lyapunov_verdict",
           "split_inertia_verdict"]



def _abs(x):
    return sum(np.abs(p) for p in x) if isinstance(x, tuple) else np.abs(x)


def bounded_product(A, B):
    """A @ B in three-term multi-float (float arrays or multi-floats) and the bound on its
    truncation and renormalisation (entrywise)."""
    P = mf_matmul(A, B, 3)
    a, b = _abs(A), _abs(B)
    inner = a.shape[1]
    trunc = (MULTIFLOAT_REL * inner * a.max(axis=1, keepdims=True) * b.max(axis=0, keepdims=True)
             + MULTIFLOAT_REL * np.abs(P[0]))
    return P, trunc * (1 + 8 * U)


def _sum(x, y, ex, ey):
    """x + y renormalised to three terms, with the inputs' bounds and the renormalisation's."""
    s = mf_add(x, y, 3)
    return s, (ex + ey + MULTIFLOAT_REL * (np.abs(x[0]) + np.abs(y[0]))) * (1 + 8 * U)


def _sum_difference_basis(m):
    """(S, m S^{-1}): S with rows 1^T and e_k^T - e_1^T (k >= 2), both integer."""
    S = np.eye(m)
    S[1:, 0] = -1.0
    S[0] = 1.0
    mSi = m * np.eye(m) - 1.0
    mSi[:, 0] = 1.0
    return S, mSi


def sum_difference_similarity(W, E, N):
    """(S (x) I) W (m S^{-1} (x) I) for the multi-float W within E of the exact matrix, error-free
    up to the returned entrywise bound."""
    S, mSi = _sum_difference_basis(W[0].shape[0] // N)
    A, Ea = left_kron(S.T, W, E)                                   # (S (x) I) W
    B, Eb = left_kron(mSi, tuple(p.T for p in A), Ea.T)            # ... (m S^{-1} (x) I), transposed
    return tuple(p.T for p in B), Eb.T


def g_similarity(Wp, Ep, N, H):
    """G Wp G^{-1} with G = [[I, 0], [-H, I]] (H a float array or a multi-float, whose exact
    sum G then holds) for the multi-float Wp within Ep, as a three-term multi-float with its
    entrywise bound."""
    n = Wp[0].shape[0]
    aH = _abs(H) * (1 + 4 * U)
    # G Wp: the bottom block rows less H times the top ones
    top, bot = tuple(p[:N] for p in Wp), tuple(p[N:] for p in Wp)
    HT, eh = bounded_product(H, top)
    bot, eb = _sum(bot, mf_neg(HT), Ep[N:] + aH @ Ep[:N] * (1 + (N + 8) * U), eh)
    GW = tuple(np.vstack([t, b]) for t, b in zip(top, bot))
    EG = np.vstack([Ep[:N], eb])
    # (G Wp) G^{-1}: the first block column plus the others times H
    Yc, Yf = tuple(p[:, :N] for p in GW), tuple(p[:, N:] for p in GW)
    YH, ey = bounded_product(Yf, H)
    Yc, ec = _sum(Yc, YH, EG[:, :N] + EG[:, N:] @ aH * (1 + (n + 8) * U), ey)
    return (tuple(np.hstack([c, f]) for c, f in zip(Yc, Yf)),
            np.hstack([ec, EG[:, N:]]))


def _riccati_residual(Wp, N, H):
    """The lower left block of G Wp G^{-1}, [-H, I] Wp [I; H] = (W_rc - H W_cc) +
    (W_rr - H W_cr) H, the Riccati residual of H for Wp, in three-term multi-float: the
    products that block needs alone, all of N columns, and no bound (it only chooses H's
    correction)."""
    def block(rows, cols):
        return tuple(p[rows, cols] for p in Wp)
    top, bot, left, right = slice(None, N), slice(N, None), slice(None, N), slice(N, None)
    crH = mf_matmul(block(top, right), H, 3)
    first = mf_add(block(bot, left), mf_neg(mf_matmul(H, block(top, left), 3)), 3)
    second = mf_add(mf_matmul(block(bot, right), H, 3), mf_neg(mf_matmul(H, crH, 3)), 3)
    return mf_add(first, second, 3)


def split_similarity(W, E, N, H):
    """(W~, E~): m K^{-1} W K of the module (H a float array or a multi-float) for the
    multi-float W within the entrywise bound E of the exact matrix, as a three-term
    multi-float within E~ of the exact m K^{-1} W K."""
    Wp, Ep = sum_difference_similarity(W, E, N)
    return g_similarity(Wp, Ep, N, H)


def _mirrored(parts, E):
    """The upper triangle of a multi-float and of its entrywise bound, mirrored: exactly
    symmetric, and still an enclosure where the exact matrix is symmetric."""
    def mirror(a):
        return np.triu(a) + np.triu(a, 1).T
    return tuple(mirror(p) for p in parts), mirror(E)


def _times_abs(E, M):
    """An upper bound on E |M| (E >= 0 entrywise), past its rounding."""
    return (E @ np.abs(M)) * (1 + (E.shape[1] + 8) * U)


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
        e1[:, c] = trunc + _times_abs(E[:, c], Di)
    out = [p.copy() for p in P]
    e2 = e1.copy()
    for r, Di in zip(cols, D):
        prod, trunc = bounded_product(Di.T, tuple(p[r, :] for p in P))
        for o, q in zip(out, prod):
            o[r, :] = q
        e2[r, :] = trunc + _times_abs(e1[r, :].T, Di).T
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
        (Demmel, SIAM J. Numer. Anal. 20 (1983) 599-610).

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
    parts = multifloat(X, 3, renormalise=isinstance(X, tuple))
    E = np.zeros_like(parts[0]) if X_error is None else np.asarray(X_error, dtype=float)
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
    # R = B^T - F G and S = A - B G - G^T R, each within its input and truncation bounds
    FG, e_fg = bounded_product(F, G)
    R, e_r = _sum(mf_transpose(B), mf_neg(FG), E_B.T, e_fg + _times_abs(E_F, G))
    r = _frobenius_up(np.abs(mf_to_float(R)) + e_r)
    BG, e_bg = bounded_product(B, G)
    GR, e_gr = bounded_product(G.T, R)
    S, e_s = _sum(A, mf_neg(BG), E_A, e_bg + _times_abs(E_B, G))
    S, e_s = _sum(S, mf_neg(GR), e_s, e_gr + _times_abs(e_r.T, G).T)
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
                   f"by blocks: F (order {F[0].shape[0]}) and S (order {N}){basis}")


def _split_inequality(Wt, Et, Xt):
    """Q = -(W~^T X~ + X~ W~) for the float X~ and the multi-float W~ within Et of the exact
    one: a three-term multi-float and an entrywise bound on its distance to the exact Q."""
    P, e_p = bounded_product(Xt, Wt)
    e = e_p + _times_abs(Et.T, Xt).T            # |X~| Et, X~ symmetric
    return _sum(mf_neg(P), mf_neg(mf_transpose(P)), e, e.T)


def split_lyapunov_verdict(Wt, Et, Xt, N, escalate=True):
    """Whether X~ > 0 and W~^T X~ + X~ W~ < 0, proven for every W~ within the entrywise bound
    Et of the multi-float ``Wt``, both by blocks (:func:`split_definite`): the inequality
    is formed in three-term multi-float at the full order, and decided at orders N and
    n - N. Returns a Verdict as :func:`lmi.proofs.verify.lyapunov_verdict` does."""
    t0 = clock.now()
    vx = split_definite(Xt, N, escalate=escalate, fast_block=N)
    if vx.holds is not True:
        return dataclasses.replace(vx, detail=f"X > 0: {vx.detail or 'fails'}",
                                   seconds=clock.now() - t0)
    Q, e_q = _split_inequality(Wt, Et, Xt)
    vq = split_definite(Q, N, e_q, escalate=escalate, fast_block=N)
    if vq.holds is not True:
        return dataclasses.replace(vq, detail=f"W^T X + X W < 0: {vq.detail or 'fails'}",
                                   seconds=clock.now() - t0)
    return Verdict(True, higher_precision(vx.precision, vq.precision),
                   min(vx.margin, vq.margin), max(vx.level, vq.level), clock.now() - t0,
                   f"X > 0 and W^T X + X W < 0 {vq.detail}")


def split_inertia_verdict(Wt, Et, Xt, N, escalate=True):
    """Whether W~ has an eigenvalue in the open right half-plane, proven for every W~ within
    Et of ``Wt``: W~^T X~ + X~ W~ < 0 by blocks (:func:`split_definite`) and a vector x with
    x^T X~ x < 0 (Ostrowski and Schneider, as :func:`lmi.proofs.verify.inertia_verdict`).
    x = [v; -G v] with G = F^{-1} B^T and v the least eigenvector of A - B G, X~'s blocks:
    a negative eigenvalue of X~ lies in its Schur complement."""
    t0 = clock.now()
    Q, e_q = _split_inequality(Wt, Et, Xt)
    vq = split_definite(Q, N, e_q, escalate=escalate, fast_block=N)
    if vq.holds is not True:
        return Verdict(None, vq.precision, vq.margin, vq.level, clock.now() - t0,
                       f"W^T X + X W < 0 not proven: {vq.detail or 'fails'}")
    A, B, F = Xt[:N, :N], Xt[:N, N:], Xt[N:, N:]
    try:
        G = sla.cho_solve(sla.cho_factor(F), B.T)
    except np.linalg.LinAlgError:
        G = np.linalg.lstsq(F, B.T, rcond=None)[0]
    S = A - B @ G
    w, V = np.linalg.eigh((S + S.T) / 2)
    x = np.concatenate([V[:, 0], -G @ V[:, 0]])
    neg = negative_witness(functools.partial(quadratic_form, Xt), x, 0.0)
    if neg is None:
        return Verdict(None, vq.precision, vq.margin, vq.level, clock.now() - t0,
                       f"no vector with v^T X v < 0 proven (Schur complement's least "
                       f"eigenvalue {w[0]:.3e})")
    return Verdict(True, vq.precision, vq.margin, vq.level, clock.now() - t0,
                   f"v^T X v / v^T v <= {neg:.3e} with W^T X + X W < 0 {vq.detail}")


#: Refinements of the fast manifold H in multi-float (:func:`split_verdict`).
H_REFINEMENTS = 2


def split_verdict(W, E, N, stable, Z=None, escalate=True):
    """The proof of the module for W^(chi) given as a multi-float ``W`` within the entrywise
    bound ``E`` of the exact one (:func:`lmi.proofs.formation.w_parts`): that it is Hurwitz
    (``stable``) or that it has an eigenvalue in the open right half-plane.

    H is refined :data:`H_REFINEMENTS` times against the Riccati residual of the exact
    similar matrix (its lower left block, formed in multi-float), and kept as a three-term
    multi-float: in double that residual stalls at eps ||A_rr|| ||H||, orders of magnitude
    above what the Lyapunov weight of the fast block, ~1 / (distance to the threshold),
    tolerates in the proof. Each refinement solves the linearised equation, so the residual
    left is of the order of the previous one squared: the fast weight beta multiplies it in
    the inequality's off-diagonal block, whose square over beta shifts the slow block.

    Returns
    -------
    (Verdict or None, why): None with the reason where no candidate could be built (the
    split's fixed point does not converge, or its fast block admits no Lyapunov weight).
    """
    m = W[0].shape[0] // N
    Wp, Ep = sum_difference_similarity(W, E, N)
    # the construction from the double part (no bound needed: it only chooses)
    A = mf_to_float(Wp)
    blocks = A[:N, :N], A[:N, N:], A[N:, :N], A[N:, N:]
    sp = fast_manifold(*blocks)
    if not sp.converged:
        return None, (f"the fast manifold's fixed point did not converge (relative residual "
                      f"{sp.residual:.1e})")
    H = sp.H
    for _ in range(H_REFINEMENTS):
        D = refine_fast_manifold(sp, mf_to_float(_riccati_residual(Wp, N, H)), blocks[3])
        H = multifloat((H, D) if isinstance(H, np.ndarray) else H + (D,), 3,
                       renormalise=True)
    Wt, Et = g_similarity(Wp, Ep, N, H)
    # the candidate from the matrix proven, not from its blocks recombined in double
    Wf = mf_to_float(Wt)
    try:
        # the weight of r = x_k - x_1 that is the orthonormal basis' I (x) Z
        Xt, _, _ = split_lyapunov(Wf[:N, :N], Wf[N:, N:], Wf[:N, N:], m, Z,
                                  weight=np.eye(m - 1) - 1.0 / m)
    except (np.linalg.LinAlgError, NumericalFailure, ValueError) as exc:
        reraise_input_error(exc)
        return None, f"no Lyapunov matrix of the split: {exc}"
    if Xt is None:
        return None, "the fast block admits no Lyapunov weight (Q_Z is not positive definite)"
    Xt = (Xt + Xt.T) / 2
    if Wt[0].shape[0] > CONGRUENCE_MAX_DIM:
        # past the full order's escalation the blocks decide at orders N and n - N
        v = (split_lyapunov_verdict(Wt, Et, Xt, N, escalate) if stable
             else split_inertia_verdict(Wt, Et, Xt, N, escalate))
        return v, None
    v = (lyapunov_verdict(Wt, Xt, W_error=Et, escalate=escalate) if stable
         else inertia_verdict(Wt, Xt, W_error=Et, escalate=escalate))
    return v, None
