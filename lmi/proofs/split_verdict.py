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
"""

import numpy as np

from ocp.multifloat import mf_add, mf_matmul, mf_neg, mf_to_float
from ocp.observer.slow_fast import fast_manifold, refine_fast_manifold, split_lyapunov
from ocp.rounding import UNIT_ROUNDOFF as U, MULTIFLOAT_REL
from ocp.errors import NumericalFailure, reraise_input_error

from .verify import left_kron, inertia_verdict, lyapunov_verdict

__all__ = ["split_verdict", "split_similarity"]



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


def split_verdict(W, E, N, stable, Z=None, escalate=True):
    """The proof of the module for W^(chi) given as a multi-float ``W`` within the entrywise
    bound ``E`` of the exact one (:func:`lmi.proofs.formation.w_parts`): that it is Hurwitz
    (``stable``) or that it has an eigenvalue in the open right half-plane.

    H is refined once against the Riccati residual of the exact similar matrix (its lower
    left block, formed in multi-float), and kept as the exact sum H + D of the two floats: in
    double that residual stalls at eps ||A_rr|| ||H||, orders of magnitude above what the
    Lyapunov weight of the fast block, ~1 / (distance to the threshold), tolerates in the
    proof.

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
    D = refine_fast_manifold(sp, mf_to_float(_riccati_residual(Wp, N, sp.H)), blocks[3])
    H = (sp.H, D)
    Hf = sp.H + D
    Acc, Acr, _, Arr = blocks
    try:
        # the weight of r = x_k - x_1 that is the orthonormal basis' I (x) Z
        Xt, _, _ = split_lyapunov(Acc + Acr @ Hf, Arr - Hf @ Acr, Acr, m, Z,
                                  weight=np.eye(m - 1) - 1.0 / m)
    except (np.linalg.LinAlgError, NumericalFailure, ValueError) as exc:
        reraise_input_error(exc)
        return None, f"no Lyapunov matrix of the split: {exc}"
    if Xt is None:
        return None, "the fast block admits no Lyapunov weight (Q_Z is not positive definite)"
    Xt = (Xt + Xt.T) / 2
    Wt, Et = g_similarity(Wp, Ep, N, H)
    v = (lyapunov_verdict(Wt, Xt, W_error=Et, escalate=escalate) if stable
         else inertia_verdict(Wt, Xt, W_error=Et, escalate=escalate))
    return v, None
