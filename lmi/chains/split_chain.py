"""Certify W^(chi) (eq. 26) Hurwitz from a certified tail down toward its threshold, by links
built in the coordinates of its slow-fast split.

A link of :mod:`lmi.chains.chain` needs the eigendecomposition of the whole W^(chi), which near the
threshold of the 7 x 7 grids is not accurate enough to build a Lyapunov matrix from: the slow
consensus mode's eigenvalue sits inside the rounding level of a matrix of norm ~chi. In the
coordinates of :mod:`lmi.proofs.split_verdict`,

    W~(chi) = m K^{-1} W^(chi) K,   K^{-1} = G (S (x) I),   G = [[I, 0], [-H_c, I]],

with H_c the fast manifold at the link's centre chi = c, the slow block of W~(c) is the slow
subsystem A_s (order N, norm that of W_0), whose eigenvalues are accurate in double. The
link's matrix has the blocks of :func:`ocp.observer.slow_fast.split_lyapunov`'s,

    X~ = [[X_s, X_sf], [X_sf^T, beta P (x) Z]],   X_s = Re(V^{-H} diag(|Re w|^{-1/2}) V^{-1}),

for A_s = V diag(w) V^{-1}: the modal matrix with each mode weighted by |Re w|^{-1/2}, so that
the slow block of its inequality, V^{-H} diag(2 |Re w|^{1/2}) V^{-1}, weighs the slowest
modes neither as little as the modal matrix (diag(2 |Re w|)) nor as much as the unit
Lyapunov solution, whose norm makes the link narrow. X_sf solves the coupling's Sylvester
equation at c and beta = f ||C|| / lambda_min(Q_Z), f times the least weight that dominates
C. Away from c two mismatches enter the inequality: the fast manifold H_c no longer fits,
through the fast block's weight beta, so a larger beta shortens the link; and X_sf no longer
solves the Sylvester equation, whose residual, -(chi - c) X_sf M_rr, the fast block's margin
must absorb, so a larger beta lengthens it. Which one binds depends on the design (for the
paper's T the first, for T = I the second, by orders of magnitude), so f is chosen among
:data:`BETA_FACTORS`, and Z (:func:`fast_weight`, P = I - 1 1^T / m) among :data:`THETAS`,
once per chain, at its first link, for the widest interval: Z near T conditions the fast
block, ~ -chi (P D (x) Z T^{-1}), however ill-conditioned T is.

For the fixed P = K^{-T} X~ K^{-1}, P W^(chi) + W^(chi)^T P is affine in chi, so X~ > 0 and
W~(a)^T X~ + X~ W~(a) < 0 at both ends a, b (:func:`lmi.proofs.verify.lyapunov_verdict`, on W~
formed error-free from W^(chi) of the design's floats, :func:`lmi.proofs.formation.w_parts`, up to its
bound) prove W^(chi) Hurwitz on [a, b]. The interval is read off the pencil in double, in
the coordinates scaled by the inequality's diagonal (where its least eigenvalue is not lost
to the fast block's norm), and shrunk by :data:`lmi.chains.chain.SHRINK`. The chain is built
downward from the tail, so that every link it adds lowers the certified chi: it stops at
its floor, at its link budget, or at the first link that is not proven, and it certifies
[lowest proven end, inf) with the tail's certificate.
"""


import numpy as np
import scipy.linalg as sla
from scipy.sparse.linalg import LinearOperator, eigsh

from ocp import clock
from ocp.clock import Deadline
from ocp.errors import NumericalFailure
from ocp.linalg import norm_2, scalar_multiple_of_identity
from ocp.linalg import symmetric_part as _sym
from ocp.observer import coupling_direction
from ocp.multifloat import mf_renormalise, two_prod
from ocp.observer.slow_fast import coupling_sylvester, dominating_weight, fast_manifold
from ocp.rounding import UNIT_ROUNDOFF as U, MULTIFLOAT_REL, gamma

from ..proofs.formation import coupling_parts, w_parts
from .chain import (CHAIN_ESCALATE_MAX_DIM, link_record, SHRINK, TIME_CREEP_FACTOR, ChainResult,
                    too_slow, links_to)
from ..proofs.by_blocks import bounded_product, split_definite
from ..proofs.split_verdict import g_similarity, sum_difference_similarity
from ..proofs.verify import CONGRUENCE_MAX_DIM, definite_verdict, lyapunov_verdict

__all__ = ["split_chain", "split_link_matrix", "fast_weight", "BETA_FACTOR", "BETA_FACTORS",
           "SLOW_WEIGHT_POWER", "THETAS"]

#: The Lyapunov matrix of the lowest link, whose lower end is the certified chi.
MATRIX = ("K^-T [[X_s, X_sf], [X_sf^T, beta (I - 1 1^T / m) (x) Z]] K^-1 in the slow-fast "
          "split's coordinates at the lowest link's centre, Z = cos(theta) T/||T|| + "
          "sin(theta) I")
INDEPENDENT = ("each link's ends decided by lmi.proofs.verify on W(chi) formed error-free from the "
               "design's floats in the split's coordinates (the links' construction in double "
               "does not enter); the tail by its own certificate")

#: beta dominates the slow-fast cross term by this factor, where the search over
#: :data:`BETA_FACTORS` begins (see the module).
BETA_FACTOR = 1.2
#: The factors f of the fast block's weight tried at a chain's first link, a decade apart
#: (near its optimum the interval varies slowly with f): below BETA_FACTOR where the fast
#: manifold's mismatch binds, far above it where the coupling's Sylvester residual does.
BETA_FACTORS = tuple(BETA_FACTOR * 10.0 ** k for k in range(-2, 8))
#: The slow modes' weights |Re w|^-p in X_s (see the module).
SLOW_WEIGHT_POWER = 0.5
#: A link's centre is placed so that its upper end, at the previous link's relative reach,
#: clears the end it must cover by this fraction of that reach.
REACH_SAFETY = 0.85
#: The angles theta of the fast block's weight Z (:func:`fast_weight`) tried at a chain's
#: first link: the consensus rung's below its two largest (whose Z, near I, leaves the fast
#: block as ill-conditioned as T), and one below them, where Z nearer T conditions the fast
#: block better until (P (x) Z) A_f stops being negative definite.
THETAS = (0.15, 0.05, 0.015, 0.005, 0.0015)
#: Most tries of one link's centre (the first at the previous link's reach, then at its own).
CENTRE_TRIES = 3


def _sum_difference_double(A, N):
    """(S (x) I) A (m S^{-1} (x) I) in double (construction only), block by block: the first
    block row the sum of all, the others each less the first; then the same on the columns
    with m S^{-1} = [1, m e_k - 1]."""
    m = A.shape[0] // N
    B = A.reshape(m, N, A.shape[1])
    rows = np.concatenate([B.sum(axis=0, keepdims=True), B[1:] - B[:1]]).reshape(A.shape)
    C = rows.reshape(A.shape[0], m, N)
    total = C.sum(axis=1, keepdims=True)
    cols = np.concatenate([total, m * C[:, 1:] - total], axis=1)
    return cols.reshape(A.shape)


def _g_similarity_double(A, H, N):
    """G A G^{-1} with G = [[I, 0], [-H, I]] in double (construction only)."""
    B = A.copy()
    B[N:] -= H @ A[:N]
    B[:, :N] += B[:, N:] @ H
    return B


def _fast_weighted(Z, B):
    """((I - 1 1^T / m) (x) Z) B for B of (m - 1) N rows, without the Kronecker matrix."""
    N = Z.shape[0]
    blocks = B.reshape(-1, N, B.shape[1])
    blocks = blocks - blocks.sum(axis=0, keepdims=True) / (blocks.shape[0] + 1)
    return np.einsum("pq,iqk->ipk", Z, blocks).reshape(B.shape)


def _weighted(Xs, Xsf, beta, Z, B):
    """X~ B for X~ = [[X_s, X_sf], [X_sf^T, beta (I - 1 1^T / m) (x) Z]] without forming the
    Kronecker block: O(N n^2) instead of n^3."""
    N = Z.shape[0]
    top, bot = B[:N], B[N:]
    return np.vstack([Xs @ top + Xsf @ bot, Xsf.T @ top + beta * _fast_weighted(Z, bot)])


def fast_weight(T, theta):
    """Z = cos(theta) T / ||T||_2 + sin(theta) I, the consensus rung's family
    (:mod:`lmi.ladder.consensus_lyapunov`): with Z near T the fast block's weight (P (x) Z) A_f is
    near -chi (P D (x) I), well conditioned however ill-conditioned T is."""
    T = (T + T.T) / 2
    return np.cos(theta) * T / norm_2(T) + np.sin(theta) * np.eye(T.shape[0])


def _pencil_extremes(L, E):
    """(g_min, g_max) of L^{-1} E L^{-T} by Lanczos (products by triangular solves, never
    formed)."""
    n = L.shape[0]

    def mv(v):
        y = sla.solve_triangular(L, v, lower=True, trans="T", check_finite=False)
        return sla.solve_triangular(L, E @ y, lower=True, check_finite=False)
    op = LinearOperator((n, n), matvec=mv, dtype=float)
    rng = np.random.default_rng(0)
    v0 = rng.standard_normal(n)
    lo = float(eigsh(op, k=1, which="SA", v0=v0, tol=1e-6, return_eigenvectors=False)[0])
    hi = float(eigsh(op, k=1, which="LA", v0=v0, tol=1e-6, return_eigenvectors=False)[0])
    return lo, hi


class _SplitAt:
    """What a link at chi = c needs whatever its fast block's weight: the fast manifold H, the
    slow subsystem's X_s and the coupling's X_sf, and G W~(c) G^{-1}, G M~ G^{-1} in double
    (construction only); ``why`` where there is none."""

    def __init__(self, Wp0, Mp, N, c, H0=None):
        self.c, self.N, self.why = c, N, None
        A = Wp0 - c * Mp
        Acc, Acr, Arc, Arr = A[:N, :N], A[:N, N:], A[N:, :N], A[N:, N:]
        sp = fast_manifold(Acc, Acr, Arc, Arr, H0=H0)
        if not sp.converged:
            self.why = (f"the fast manifold's fixed point did not converge at chi = {c:.6g} "
                        f"(relative residual {sp.residual:.1e})")
            return
        self.H, As, self.Af = sp.H, sp.slow, sp.fast
        w, V = np.linalg.eig(As)
        if not w.real.max() < 0:
            self.why = f"the slow subsystem is not Hurwitz at chi = {c:.6g}"
            return
        try:
            Vi = np.linalg.inv(V)
            self.Xs = _sym((Vi.conj().T @ (np.abs(w.real)[:, None] ** -SLOW_WEIGHT_POWER
                                           * Vi)).real)
            self.Xsf = coupling_sylvester(As, self.Af, self.Xs @ Acr)
        except (np.linalg.LinAlgError, NumericalFailure) as exc:
            self.why = f"no split Lyapunov matrix at chi = {c:.6g}: {exc}"
            return
        C = Acr.T @ self.Xsf
        self.C_norm = norm_2(C + C.T)
        self.GA = _g_similarity_double(A, self.H, N)
        self.GM = _g_similarity_double(Mp, self.H, N)

    def link(self, Z, factor=BETA_FACTOR):
        """(X~, (lo, hi)) for the fast block's weight Z, beta ``factor`` times the least that
        dominates the cross term, or (None, why)."""
        N, c, Af = self.N, self.c, self.Af
        beta, _, _ = dominating_weight(_fast_weighted(Z, Af), self.C_norm, factor)
        if beta is None:
            return None, "the fast block admits no Lyapunov weight"
        D = _weighted(self.Xs, self.Xsf, beta, Z, self.GA)
        E = _weighted(self.Xs, self.Xsf, beta, Z, self.GM)
        D, E = -(D + D.T), E + E.T
        d = np.abs(np.diag(D)) ** -0.5
        try:
            L = np.linalg.cholesky(d[:, None] * D * d[None, :])
        except np.linalg.LinAlgError:
            return None, f"the split matrix's inequality is not definite at chi = {c:.6g}"
        g_min, g_max = _pencil_extremes(L, d[:, None] * E * d[None, :])
        # -D(c + t) = L (I + t G) L^T
        lo = c - (np.inf if g_max <= 0 else 1.0 / g_max)
        hi = c + (np.inf if g_min >= 0 else 1.0 / -g_min)
        m = Af.shape[0] // N + 1
        Xt = np.block([[self.Xs, self.Xsf],
                       [self.Xsf.T, beta * np.kron(np.eye(m - 1) - 1.0 / m, Z)]])
        return (Xt + Xt.T) / 2, (lo, hi)


def split_link_matrix(Wp0, Mp, N, c, Z=None, H0=None, factor=BETA_FACTOR):
    """(H, X~, (lo, hi)) of the module at chi = c from the double sum-difference matrices
    W_0 and M (:func:`_sum_difference_double`), with the fast block's weight Z (default I)
    and beta ``factor``: the fast manifold (its fixed point started at ``H0`` where given),
    the link's Lyapunov matrix and the interval of the pencil in double where its
    inequality holds, or (None, None, why)."""
    sp = _SplitAt(Wp0, Mp, N, c, H0)
    if sp.why:
        return None, None, sp.why
    Xt, iv = sp.link(np.eye(N) if Z is None else Z, factor)
    return (None, None, iv) if Xt is None else (sp.H, Xt, iv)


class _ExactParts:
    """W^(chi) of the design's floats in the sum-difference coordinates, as W_0~ + chi C~
    with both three-term multi-floats and their entrywise bounds formed once
    (W_0 with its rounding bound, the coupling by :func:`lmi.proofs.formation.w_parts` at chi = 1), so that a link
    needs at most one G-similarity of each, not the whole formation at each end."""

    def __init__(self, data, N):
        self.N = N
        # W_0 of the design's floats, error-free up to its bound
        self.W0, self.E0 = sum_difference_similarity(data.W0_parts, data.W0_error, N)
        zero = np.zeros_like(data.W0)
        C, EC = w_parts(data._replace(W0=zero, W0_parts=(zero,) * 3, W0_error=zero),
                        1.0)                           # -blkdiag(T_j^-1)(L_1 (x) I)
        self.C, self.EC = sum_difference_similarity(C, EC, N)

    def in_link(self, H):
        """(W_0~, E_0, C~, E_C) in the coordinates of G = [[I, 0], [-H, I]]."""
        W0, E0 = g_similarity(self.W0, self.E0, self.N, H)
        C, EC = g_similarity(self.C, self.EC, self.N, H)
        return W0, E0, C, EC


def _at(parts, chi):
    """W~(chi) = W_0~ + chi C~ (``parts`` of :meth:`_ExactParts.in_link`), chi C~ exact by
    :func:`ocp.multifloat.two_prod`, renormalised to three terms, with its bound: the two
    inputs' and the renormalisation's, 2^-130 of the parts' magnitudes (lmi.proofs.verify)."""
    W0, E0, C, EC = parts
    terms = list(W0)
    for p in C:
        terms.extend(two_prod(float(chi), p))
    W = mf_renormalise(terms, 3)
    mag = sum(np.abs(t) for t in terms)
    bound = (E0 + abs(float(chi)) * EC * (1 + 4 * U) + 4 * MULTIFLOAT_REL * mag) * (1 + 8 * U)
    return W, bound


def _local_widest(n, start, width):
    """The index in range(n) a local search finds widest by ``width(i)`` (from ``start``,
    toward the wider neighbour while it widens; where none near ``start`` gives a link,
    -inf, the widest of all), or None where none does."""
    i = start
    while True:
        j = max((k for k in (i - 1, i + 1) if 0 <= k < n), key=width, default=None)
        if j is None or not width(j) > width(i):
            break
        i = j
    if width(i) == -np.inf:
        i = max(range(n), key=width)
    return None if width(i) == -np.inf else i


def _widest_weight(Wp0, Mp, N, need, reach, T):
    """(theta, f, their relative reach) of :data:`THETAS` and :data:`BETA_FACTORS` whose
    fast block's weight beta (P (x) Z) gives the link centred below ``need`` (as
    :func:`_centred_link` centres it) the widest pencil interval, or (None, None, reach)
    where none gives a link: chosen once, at a chain's first link, on one split (only the
    weight's part of a link depends on them), by a local search over the angles from the
    middle one at :data:`BETA_FACTOR`, then over the factors from BETA_FACTOR."""
    c = need / (1.0 + REACH_SAFETY * SHRINK * reach)
    sp = _SplitAt(Wp0, Mp, N, c)
    if sp.why:
        return None, None, reach
    # for T = t I every angle gives Z = I, up to the scale beta absorbs
    thetas = THETAS[:1] if scalar_multiple_of_identity(T) else THETAS
    widths = {}

    def width(theta, f):
        if (theta, f) not in widths:
            Xt, iv = sp.link(fast_weight(T, theta), f)
            widths[theta, f] = -np.inf if Xt is None else min(c - iv[0], iv[1] - c) / c
        return widths[theta, f]
    i = _local_widest(len(thetas), len(thetas) // 2, lambda k: width(thetas[k], BETA_FACTOR))
    if i is None:
        return None, None, reach
    theta = thetas[i]
    k = _local_widest(len(BETA_FACTORS), BETA_FACTORS.index(BETA_FACTOR),
                      lambda k: width(theta, BETA_FACTORS[k]))
    return theta, BETA_FACTORS[k], width(theta, BETA_FACTORS[k])


def _centred_link(Wp0, Mp, N, need, reach, Z, floor, prev=None, factor=BETA_FACTOR):
    """(c, a, b, H, X~) of a link whose shrunk upper end b reaches ``need`` (the fast block's
    weight Z, its beta ``factor`` times the least dominating one), centred at the
    previous link's relative reach (not below ``floor``) and then at its own, or at a
    quarter of it where no link could be built there (links narrow toward the threshold, so
    the previous reach can carry the centre past it), or (None, ..., why). ``prev``: the
    previous link's (H, c), whose H c / chi starts the fast manifold's fixed point (to first
    order in 1 / chi the manifold is H_1 / chi)."""
    why = None
    for _ in range(CENTRE_TRIES):
        c = max(need / (1.0 + REACH_SAFETY * SHRINK * reach), floor)
        H0 = None if prev is None else prev[0] * (prev[1] / c)
        H, Xt, iv = split_link_matrix(Wp0, Mp, N, c, Z, H0, factor)
        if H is None:
            why, reach = iv, reach / 4
            continue
        lo, hi = iv
        b = c + SHRINK * (hi - c) if np.isfinite(hi) else need
        a = max(c - SHRINK * (c - lo), 0.0)
        if b >= need:
            return c, a, b, H, Xt, None
        reach = (hi - c) / c
        why = (f"its pencil interval at chi = {c:.6g} ends at {hi:.6g}, below "
               f"{need:.6g}")
    return None, None, None, None, None, why


def _abs_similarity(F, aH, N):
    """|G| F |G^{-1}| for a non-negative F, |G| = [[I, 0], [|H|, I]] = |G^{-1}|."""
    F = F.copy()
    F[N:] += aH @ F[:N]
    F[:, :N] += F[:, N:] @ aH
    return F


def _in_double(exact, chi):
    """(A, R): W~(chi) = W_0~ + chi C~ of ``exact`` (:class:`_ExactParts`) in the
    sum-difference coordinates rounded to double, and an entrywise bound R on its distance
    to the exact matrix of the design's floats (the multi-floats' lower terms and bounds,
    the roundings of chi C~_0 and of the sum), enlarged past its own rounding."""
    p = float(chi) * exact.C[0]
    A = exact.W0[0] + p
    R = (sum(np.abs(t) for t in exact.W0[1:]) + exact.E0
         + abs(float(chi)) * (sum(np.abs(t) for t in exact.C[1:]) + exact.EC)
         + U * (np.abs(A) + np.abs(p))) * (1 + 16 * U)
    return A, R


def _split_in_double(exact, H, chi):
    """(W~, E): W~(chi) of ``exact`` (:class:`_ExactParts`) in the coordinates of
    G = [[I, 0], [-H, I]] rounded to double, and an entrywise bound E on its distance to the
    exact G W~(chi) G^{-1} of the design's floats. W_0~ + chi C~ is rounded to double (its
    lower terms and bounds carried in E) and multiplied by G in double (gamma_N |H| |.|,
    N inner terms); the product by H on the right, whose (m - 1) N inner terms would cost
    gamma_(mN) in double where its sums cancel (the fast manifold makes the lower left block
    small), in three-term multi-float (:func:`lmi.proofs.split_verdict.bounded_product`). One such product
    instead of the four of :meth:`_ExactParts.in_link`."""
    N, n = exact.N, exact.W0[0].shape[0]
    A, R = _in_double(exact, chi)
    aH = np.abs(H)
    B = A.copy()
    B[N:] -= H @ A[:N]
    e1 = np.zeros_like(A)
    e1[N:] = gamma(N) * (aH @ np.abs(A[:N])) + U * np.abs(B[N:])
    e1[:, :N] += e1[:, N:] @ aH                   # step one's error carried through G^{-1}
    P, trunc = bounded_product(B[:, N:], H)
    s1 = B[:, :N] + P[0]
    s2 = s1 + P[1]
    B[:, :N] = s2 + P[2]
    e1[:, :N] += trunc + U * (np.abs(s1) + np.abs(s2) + np.abs(B[:, :N]))
    # every bound above is a float sum or product of non-negative floats: enlarged past
    # their own roundings (gamma_(n + 16) relative covers each)
    E = (_abs_similarity(R, aH, N) + e1) * (1 + 2 * gamma(n + 16))
    return B, E


def _double_verdicts(exact, H, X, ends, escalate, vx):
    """The verdicts of X at ``ends`` on W~ rounded to double within its bound (in the split's
    coordinates, :func:`_split_in_double`; in the sum-difference ones, :func:`_in_double`,
    for H None), in double only, stopping at the first that does not hold (``vx``: X > 0
    decided)."""
    out = []
    for x in ends:
        W, bound = _in_double(exact, x) if H is None else _split_in_double(exact, H, x)
        out.append(lyapunov_verdict(W, X, W_error=bound, escalate=escalate, extended=False,
                                    x_verdict=vx))
        if out[-1].holds is not True:
            break
    return out


def _g_congruence_double(X, H, N):
    """G^T X G with G = [[I, 0], [-H, I]] in double, exactly symmetric."""
    Y = X.copy()
    Y[:, :N] -= Y[:, N:] @ H
    Y[:N] -= H.T @ Y[N:]
    return (Y + Y.T) / 2


def _verdicts(parts, X, ends, escalate, vx=None, lead=None):
    """The verdicts of X at ``ends`` for W~ = W_0~ + chi C~ of ``parts``, stopping at the
    first that does not hold (``vx``: X > 0 already decided; ``lead``: the order of the
    slow block, by which the inequality is decided past the full order's congruence),
    formed in multi-float from the start: the routes in double come first."""
    out = []
    vx = vx or definite_verdict(X, escalate=escalate)
    for x in ends:
        W, bound = _at(parts, x)
        out.append(lyapunov_verdict(W, X, W_error=bound, escalate=escalate, x_verdict=vx,
                                    leading_block=lead, in_double=False))
        if out[-1].holds is not True:
            break
    return out


#: The routes of a link's proof, cheapest first (:func:`_link_verdicts`).
ROUTES = ("direct", "split in double", "split in multi-float")


def _link_verdicts(exact, H, Xt, ends, escalate, routes=ROUTES):
    """(verdicts of the link at its ``ends``, the routes a later link tries): ``routes`` of
    :data:`ROUTES`, in turn until one proves both ends. "direct": in the sum-difference
    coordinates with the Lyapunov matrix G^T X~ G rounded to double (any float matrix is a
    candidate there, and these coordinates need no similarity by G in multi-float); then
    X~ itself in the split's coordinates, where the matrix's scales are apart, on W~ formed
    in double within its bound, and on W~ in three-term multi-float, by blocks past the
    full order's congruence. Links toward the threshold only get harder, so a later link
    begins at the route that proved this one."""
    N = exact.N
    vx = None
    for k, route in enumerate(routes):
        if route == "direct":
            X = _g_congruence_double(Xt, H, N)
            out = _double_verdicts(exact, None, X, ends, escalate,
                                   definite_verdict(X, escalate=escalate))
        else:
            # X~ > 0 once for both routes; past the full order's congruence by its blocks
            vx = vx or (definite_verdict(Xt, escalate=escalate)
                        if Xt.shape[0] <= CONGRUENCE_MAX_DIM else
                        split_definite(Xt, N, escalate=escalate, fast_block=N))
            out = (_double_verdicts(exact, H, Xt, ends, escalate, vx)
                   if route == "split in double" else
                   _verdicts(exact.in_link(H), Xt, ends, escalate, vx=vx, lead=N))
        if all(v.holds is True for v in out):
            return out, routes[k:]
    return out, routes


def _not_worth_beginning(need, floor, width, max_links, link_seconds, time_left):
    """(why a chain is not begun or None, whether the user's time limit is why): links of
    the relative pencil half-width ``width``
    (its first link's, at the weight chosen; links narrow toward the threshold, so this
    overestimates their advance) would, within ``max_links``, cover less than half of the
    way in log chi to the floor, or, at ``link_seconds`` each (an earlier chain's), take
    more than :data:`lmi.chains.chain.TIME_CREEP_FACTOR` times the time left to reach it."""
    est = links_to(need / floor, 1.0 + 2.0 * SHRINK * width)
    away = (f"not begun: at its first link's pencil interval (+-{width:.2g} relative) the "
            f"floor {floor:.6g} is about {est:.3g} links away")
    if est > 2 * max_links:
        return (f"{away}: within the {max_links} allowed ([lmi] split_chain_links) it would "
                "cover less than half of the way"), False
    if not link_seconds or time_left is None:
        return None, False
    if est * link_seconds <= TIME_CREEP_FACTOR * time_left:
        return None, False
    return (f"{away}, at {link_seconds:.2g} s per link (an earlier chain's) more than "
            f"{TIME_CREEP_FACTOR:g} x the {max(time_left, 0.0):.0f} s left of the user's "
            "time limit"), True


def split_chain(problem, design, tail, floor, T_list=None, time_budget=None, escalate=None,
                max_links=60, link_seconds=None):
    """Links of the module from ``tail`` down to ``floor``: every chi above the lowest
    proven end is certified, given the tail's own certificate of [tail, inf).

    Parameters
    ----------
    problem, design : the pattern problem and observer design (eq. 26).
    tail : float
        A chi from which on W^(chi) is proven Hurwitz otherwise (a monotone certificate).
    floor : float
        The least chi the chain goes down to (e.g. 1.01 x the design's threshold).
    T_list : list of ndarray, optional
        The per-leader T_j (default: the paper's T for every leader).
    time_budget : float, optional
        The user's opt-in wall-clock limit in seconds (None: none): no link is begun that
        the last one's cost would carry past it; ``checks["wall_clock"]`` says whether it
        stopped the chain.
    escalate : bool, optional
        Passed to :func:`lmi.proofs.verify.lyapunov_verdict` (default: as :mod:`lmi.chains.chain`, up to
        m(n+m) = :data:`lmi.chains.chain.CHAIN_ESCALATE_MAX_DIM`).
    max_links : int
        The chain's budget of links: the chain is not begun where, at its first link's
        pencil interval, the floor lies more than twice as many links away.
    link_seconds : float, optional
        An earlier chain's seconds per link: with ``time_budget``, the chain is not begun
        where the floor lies too many such links away for the time left.

    Returns
    -------
    ChainResult
        ``chi`` is the lowest proven end (None without a proven link), ``certified`` True
        when at least one link is proven, ``links`` the (a, c, b, "split") links, top first,
        ``checks`` their count, the verdicts' precisions and least margin over level, why
        the chain stopped and the seconds to its first proven link (set-up included).
    """
    t0 = clock.now()
    deadline = Deadline(time_budget)
    N = problem.N
    Wp0, Mp, exact = _chain_data(problem, design, T_list)
    if escalate is None:   # as the modal links: beyond double-double only where it is cheap
        escalate = Wp0.shape[0] <= CHAIN_ESCALATE_MAX_DIM
    links, verdicts, need, reach = [], [], float(tail), 0.01
    why = first = theta = factor = None
    routes, prev, costs = ROUTES, None, []
    T_ref = design.T if T_list is None else T_list[0]
    last = 0.0    # the last link's own seconds (its set-up and weight search apart)
    while need > floor:
        why = (f"stopped after {max_links} links" if len(links) >= max_links else
               f"stopped at the user's time limit of {time_budget:g} s"
               if deadline.passed(last) else None)
        if why:
            break
        if theta is None:
            theta, factor, reach = _widest_weight(Wp0, Mp, N, need, reach, T_ref)
            if theta is None:
                why = f"no weight of THETAS gives a link below {need:.6g}"
                break
            why, deadline.hit = _not_worth_beginning(need, floor, reach, max_links,
                                                     link_seconds, deadline.left())
            if why:
                break
        t_link = clock.now()
        c, a, b, H, Xt, why = _centred_link(Wp0, Mp, N, need, reach,
                                            fast_weight(T_ref, theta), float(floor), prev,
                                            factor)
        if c is None:
            break
        a = max(a, float(floor))
        ends, routes = _link_verdicts(exact, H, Xt, (b, a), escalate, routes)
        if not all(v.holds is True for v in ends):
            why = (f"the link [{a:.6g}, {b:.6g}] built at chi = {c:.6g} is not proven by "
                   f"lmi.proofs.verify ({'; '.join(v.precision for v in ends)})")
            break
        links.append((float(a), float(c), float(b), "split"))
        prev = (H, c)
        first = first if first is not None else clock.now() - t0
        last = clock.now() - t_link
        costs.append(last)
        verdicts.extend(zip((b, a), ends))
        reach = min(c - a, b - c) / c
        before, need = need, a
        if need > floor:    # a chain that creeps stops here, as the modal chains do
            why, by_clock = too_slow(before, need, float(floor), max_links - len(links),
                                      float(np.mean(costs)), deadline.left(),
                                      (float(tail) / need) ** (1.0 / len(links)),
                                      downward=True)
            deadline.hit = deadline.hit or by_clock
            if why:
                break
    return _chain_result(links, verdicts, why, floor, tail, clock.now() - t0,
                         {"first_link_seconds": first, "theta": theta,
                          "beta_factor": factor, "wall_clock": deadline.hit,
                          "link_seconds": float(np.mean(costs)) if costs else None})


def _chain_data(problem, design, T_list):
    """(W_0~, M~ in double, for the links' construction; :class:`_ExactParts`, for their
    proofs), W_0 the same floats as error_matrix's."""
    data = coupling_parts(problem, design, T_list)
    M = coupling_direction(problem, design, T_list)
    N = problem.N
    return (_sum_difference_double(data.W0, N), _sum_difference_double(M, N),
            _ExactParts(data, N))


def _chain_result(links, verdicts, why, floor, tail, seconds, extra):
    """The ChainResult of :func:`split_chain`'s links (top first) and their verdicts."""
    chi = links[-1][0] if links else None
    reason = (f"{len(links)} split links cover [{chi:.6g}, {tail:.6g}]"
              + (f"; {why}" if why else "") if links else
              f"no split link proven below the tail {tail:.6g}: {why}")
    checks = {"links": len(links), "covered_to": chi, "kinds": {"split": len(links)},
              "precisions": sorted({v.precision for _, v in verdicts}),
              "least_margin_over_level": (min(v.margin / v.level for _, v in verdicts)
                                          if verdicts else None),
              "stopped": why, "link_proofs": [link_record(v_chi, v) for v_chi, v in verdicts],
              **extra}
    proof = (verdicts[-1][1], MATRIX, INDEPENDENT) if links else None
    return ChainResult(chi, bool(links), reason, links, float(floor), float(tail), seconds,
                       checks, proof)
