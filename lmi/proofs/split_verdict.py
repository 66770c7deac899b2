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
by its blocks (:func:`lmi.proofs.by_blocks.split_definite`): the fast block at its own order
and the slow block's Schur complement at order N, so the rounding level is that of the slow
block, not that of the whole matrix.
"""

import dataclasses
import functools

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.multifloat import (mf_add, mf_matmul, mf_neg, mf_renormalise, mf_to_float, mf_transpose,
                            multifloat)
from ocp.observer.slow_fast import fast_manifold, refine_fast_manifold, split_lyapunov
from ocp.rounding import MULTIFLOAT_REL, UNIT_ROUNDOFF as U
from ocp.errors import NumericalFailure, reraise_input_error

from .by_blocks import abs_sum, bounded_product, bounded_sum, split_definite, times_abs
from .definite import (CONGRUENCE_MAX_DIM, Verdict, higher_precision, negative_witness,
                       quadratic_form)
from .verify import left_kron, inertia_verdict, lyapunov_verdict, mf_xw

__all__ = ["split_verdict", "split_similarity", "split_lyapunov_verdict",
           "split_inertia_verdict"]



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
    aH = abs_sum(H) * (1 + 4 * U)
    # G Wp: the bottom block rows less H times the top ones
    top, bot = tuple(p[:N] for p in Wp), tuple(p[N:] for p in Wp)
    HT, eh = bounded_product(H, top)
    bot, eb = bounded_sum(bot, mf_neg(HT), Ep[N:] + aH @ Ep[:N] * (1 + (N + 8) * U), eh)
    GW = tuple(np.vstack([t, b]) for t, b in zip(top, bot))
    EG = np.vstack([Ep[:N], eb])
    # (G Wp) G^{-1}: the first block column plus the others times H
    Yc, Yf = tuple(p[:, :N] for p in GW), tuple(p[:, N:] for p in GW)
    YH, ey = bounded_product(Yf, H)
    Yc, ec = bounded_sum(Yc, YH, EG[:, :N] + EG[:, N:] @ aH * (1 + (n + 8) * U), ey)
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


def _split_inequality(Wt, Et, Xt, N):
    """Q = -(W~^T X~ + X~ W~) for the float X~ and the multi-float W~ within Et of the exact
    one: a three-term multi-float and an entrywise bound on its distance to the exact Q.
    X~ W~ is formed through X~'s fast block beta P (x) Z where it has that structure
    (``lmi.proofs.verify``'s products, N the slow block's order)."""
    parts, e_p = mf_xw((Xt,), Wt, N)
    P = mf_renormalise(list(parts), 3)
    e = (e_p + MULTIFLOAT_REL * sum(np.abs(p) for p in parts)) * (1 + 8 * U) \
        + times_abs(Et.T, Xt).T                # |X~| Et, X~ symmetric
    return bounded_sum(mf_neg(P), mf_neg(mf_transpose(P)), e, e.T)


def split_lyapunov_verdict(Wt, Et, Xt, N, escalate=True):
    """Whether X~ > 0 and W~^T X~ + X~ W~ < 0, proven for every W~ within the entrywise bound
    Et of the multi-float ``Wt``, both by blocks (:func:`lmi.proofs.by_blocks.split_definite`):
    the inequality is formed in three-term multi-float at the full order, and decided at
    orders N and n - N. Returns a Verdict as :func:`lmi.proofs.verify.lyapunov_verdict` does."""
    t0 = clock.now()
    vx = split_definite(Xt, N, escalate=escalate, fast_block=N)
    if vx.holds is not True:
        return dataclasses.replace(vx, detail=f"X > 0: {vx.detail or 'fails'}",
                                   seconds=clock.now() - t0)
    Q, e_q = _split_inequality(Wt, Et, Xt, N)
    vq = split_definite(Q, N, e_q, escalate=escalate, fast_block=N)
    if vq.holds is not True:
        return dataclasses.replace(vq, detail=f"W^T X + X W < 0: {vq.detail or 'fails'}",
                                   seconds=clock.now() - t0)
    return Verdict(True, higher_precision(vx.precision, vq.precision),
                   min(vx.margin, vq.margin), max(vx.level, vq.level), clock.now() - t0,
                   f"X > 0 and W^T X + X W < 0 {vq.detail}")


def split_inertia_verdict(Wt, Et, Xt, N, escalate=True):
    """Whether W~ has an eigenvalue in the open right half-plane, proven for every W~ within
    Et of ``Wt``: W~^T X~ + X~ W~ < 0 by blocks (:func:`lmi.proofs.by_blocks.split_definite`)
    and a vector x with x^T X~ x < 0 (Ostrowski and Schneider, as
    :func:`lmi.proofs.verify.inertia_verdict`).
    x = [v; -G v] with G = F^{-1} B^T and v the least eigenvector of A - B G, X~'s blocks:
    a negative eigenvalue of X~ lies in its Schur complement."""
    t0 = clock.now()
    Q, e_q = _split_inequality(Wt, Et, Xt, N)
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
