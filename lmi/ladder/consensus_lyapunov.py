"""Every chi above one value from one Lyapunov matrix X = I_m (x) Z + 1 1^T (x) Y (eq. 26).

For a common T (T_j = T for every leader) the error dynamics (26) are
W^(chi) = W_0 - chi M with M = blkdiag(T^{-1}) (L_1 (x) I) = L_1 (x) T^{-1}. For

    X = I_m (x) Z + 1 1^T (x) Y,    Z, Y symmetric,

X M = L_1 (x) Z T^{-1} exactly, because 1^T L_1 = 0, so

    W^(chi)^T X + X W^(chi) = W^(chi_0)^T X + X W^(chi_0) - (chi - chi_0) L_1 (x) (Z T^{-1} + T^{-1} Z).

With L_1 >= 0 and Z T^{-1} + T^{-1} Z >= 0 (equivalently T Z + Z T >= 0, by the congruence
with T^{-1}) the left side decreases with chi; so X > 0 and W^(chi_0)^T X + X W^(chi_0) < 0
prove W^(chi) Hurwitz for every chi >= chi_0. The paper's V = sum_j e_j^T T e_j (Section 4)
is Z = T, Y = 0; with Z = T only the consensus term Y is free, and the certified chi stays
orders of magnitude above the threshold (docs/lmi.md). Here Z = cos(theta) T / ||T||_2 +
sin(theta) I: the identity part weighs the disagreement directions by how fast they decay
rather than by T.

Construction (no proof): in the orthonormal consensus basis U = [U_c, U_r]
(:func:`ocp.observer.consensus_basis`) X is blkdiag(X_c, I (x) Z) with X_c = Z + m Y, and
U^T M U = blkdiag(0, diag(mu) (x) T^{-1}). With F = chi diag(mu) (x) (Z T^{-1} + T^{-1} Z)
- sym(2 (I (x) Z) A_rr) > 0 the inequality's Schur complement in the consensus block is the
Riccati inequality of the bounded real lemma,

    A~^T X_c + X_c A~ + X_c R X_c + Q < 0,   A~ = A_cc + A_cr F^{-1} C^T,
    R = A_cr F^{-1} A_cr^T,   Q = C F^{-1} C^T,   C = A_rc^T (I (x) Z),

which has a solution X_c > 0 exactly when A~ is Hurwitz and the Hamiltonian
[[A~, R], [-Q, -A~^T]] has no eigenvalue on the imaginary axis (Zhou, Doyle & Glover,
Robust and Optimal Control, Sec. 13.4); X_c is then its stabilising solution (with Q
strictly enlarged). The least such chi is bisected for each theta, and theta is searched.

Proof (independent of the construction), at chi_0 slightly above the bisected value:
:func:`lmi.proofs.verify.lyapunov_verdict` with X passed as its two exact parts, in the integer
consensus basis S = S_m (x) I (:func:`lmi.proofs.certificate.consensus_basis_factor`) on W_0's
floats with the coupling chi_0 S^T (L_1 (x) (Z T^{-1} + T^{-1} Z)) S as an offset, a three-term
multi-float formed from T^{-1} in triple-double with its error bounded (it vanishes on the
consensus block exactly), or, where L_1 is not an integer matrix, on W^(chi_0) formed error-free
(:func:`lmi.proofs.formation.w_parts`); X > 0 from its blocks Z and Z + m Y
(:func:`lmi.proofs.verify.consensus_definite`), since the consensus block Z + m Y of a large
chi lies far below ||Z||; T Z + Z T > 0 by :func:`lmi.proofs.verify.definite_verdict` with
its formation bounded; and L_1 checked exactly to be symmetric with non-positive off-diagonal
and zero row sums (so L_1 >= 0 and 1^T L_1 = 0).

Reference: K. Zhou, J. C. Doyle, K. Glover, Robust and Optimal Control, Prentice Hall 1996,
Sec. 13.4 (the bounded real lemma and its Riccati equation).
"""

import math

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.linalg import norm_2, scalar_multiple_of_identity
from ocp.multifloat import mf_add, mf_matmul, mf_transpose, multifloat, two_prod
from ocp.observer import consensus_basis, effective_gain, error_matrix
from ocp.observer.slow_fast import consensus_blocks
from ocp.rounding import MULTIFLOAT_REL, UNDERFLOW_BOUND, UNIT_ROUNDOFF as U, gamma
from ocp.errors import reraise_input_error

from ..proofs.by_blocks import times_abs, upper_mirrored
from ..proofs.formation import coupling_parts, drift_rounding, inverse_dd, w_parts
from ..proofs.certificate import consensus_basis_factor
from ..rung import RungResult, RungStatus
from ..proofs.verify import consensus_definite, definite_verdict, lyapunov_verdict

__all__ = ["consensus_lyapunov", "identity_codesign", "laplacian_exactly_psd", "slope_verdict",
           "THETAS", "PROOF_OFFSETS", "KEY", "RESTRICTION",
           "SCALAR_RESTRICTION", "IDENTITY_RESTRICTION", "MATRIX", "INDEPENDENT"]

KEY = "consensus_lyapunov_fixed_T"
#: The family searched (a certified chi is the least found in it, not an optimum).
RESTRICTION = "Z = cos(theta) T/||T|| + sin(theta) I"
MATRIX = "I (x) Z + 1 1^T (x) Y in the consensus basis"
#: What the proof checks apart from the construction (``chi.certificate.*.independent``).
INDEPENDENT = (
    "X > 0 and W^T X + X W < 0 at chi decided by lmi.proofs.verify on W(0) and the coupling formed "
    "from T's floats (the Riccati construction in the orthonormal consensus basis does not "
    "enter); T Z + Z T > 0 decided by lmi.proofs.verify; L_1's zero row sums and signs checked "
    "exactly")
#: The family where T = t I: every angle of RESTRICTION gives Z = c I.
SCALAR_RESTRICTION = "Z = I"
#: The angles theta of Z = cos(theta) T / ||T|| + sin(theta) I searched first (then refined
#: between the best one's neighbours).
THETAS = (math.pi / 2, 0.5, 0.15, 0.05, 0.015, 0.005)
#: Where the smallest angle does best, smaller ones are tried down to this.
MIN_THETA = 1e-6
#: Most halvings below a search's start where the start itself has a consensus block.
MAX_HALVINGS = 60
#: Relative distances above the bisected chi at which the proof is tried, nearest first
#: (the proof's budget: one Riccati solve and one verdict each).
PROOF_OFFSETS = (1e-2, 3e-2, 1e-1, 0.5)
#: Relative width of the bisection in the search, and of the last one.
SEARCH_TOL, FINAL_TOL = 1e-2, 1e-3
#: Strict enlargement of Q in the Riccati equation: in the search relative to ||Q|| and small
#: (it would move the least chi); for the proof the largest of PROOF_STRICTNESS, relative to
#: ||A~|| ||X_c||, that still has a solution at the proof's chi (the margin the verdict sees;
#: below the last one an offset is not worth a verdict's cost). The least ones are for the
#: larger grids, whose consensus block is decided by blocks at its own order.
STRICTNESS = 1e-10
PROOF_STRICTNESS = (1e-2, 1e-4, 1e-6, 1e-8, 1e-10, 1e-12)
_SOLVER = "Riccati elimination"


def laplacian_exactly_psd(L1):
    """None when the float L_1 is exactly symmetric with non-positive off-diagonal and zero
    row sums (so it is a sum of w (e_i - e_j)(e_i - e_j)^T with w >= 0: L_1 >= 0 and
    1^T L_1 = 0 hold exactly), else why not. Row sums by math.fsum: correctly rounded, so
    zero exactly when the exact sum is."""
    L1 = np.asarray(L1, dtype=float)
    if not np.array_equal(L1, L1.T):
        return "L_1 is not exactly symmetric"
    off = L1 - np.diag(np.diag(L1))
    if np.any(off > 0):
        return "L_1 has a positive off-diagonal entry"
    if any(math.fsum(row) != 0.0 for row in L1):
        return "a row of L_1 does not sum to zero exactly"
    return None


def slope_verdict(T, Z):
    """A proof that T Z + Z T > 0 (so Z T^{-1} + T^{-1} Z > 0) for the float T and Z: the
    matrix formed in double, its rounding bounded by 2 gamma_n |T| |Z| + u |S| entrywise
    (Higham, Sec. 3.5), decided by :func:`lmi.proofs.verify.definite_verdict`."""
    n = T.shape[0]
    P = T @ Z
    S = P + P.T                       # fl(a + b) = fl(b + a): exactly symmetric
    g = gamma(n)
    AZ = np.abs(T) @ np.abs(Z)        # itself rounded down by at most a factor 1 - g
    E = (g * (AZ + AZ.T) * (1 + 2 * g) + U * np.abs(S)) * (1 + 4 * U)
    err = float(np.linalg.norm(E, "fro")) * (1 + 4 * U)
    return definite_verdict(S, err, escalate=False)


class _Elimination:
    """The blocks of U^T W_0 U and what the Riccati elimination needs of them (construction
    only: U is orthonormal in floating point, not exactly)."""

    def __init__(self, problem, design, T):
        m, N = problem.m, problem.N
        self.m, self.N, self.T = m, N, T
        self.Tinv = np.linalg.inv(T)
        W0 = error_matrix(problem, design, 0.0, [T] * m)
        _, Ur, mu = consensus_basis(design.L1, N)
        V = np.hstack([np.ones((m, 1)) / np.sqrt(m), Ur[::N, ::N]])
        A = consensus_blocks(W0, V, N)
        self.Acc, self.Acr = A[:N, :N], A[:N, N:]
        self.Arc, self.Arr = A[N:, :N], A[N:, N:]
        self.mu = mu

    def z_matrix(self, theta):
        """Z = cos(theta) T / ||T||_2 + sin(theta) I, exactly symmetric."""
        T = self.T
        Z = (math.cos(theta) / norm_2(T)) * T
        Z[np.diag_indices_from(Z)] += math.sin(theta)
        return (Z + Z.T) / 2

    def setup(self, Z):
        """(Z, E, C, D) with F(chi) = chi D - E."""
        N, k = self.N, self.m - 1
        ZA = np.vstack([Z @ self.Arr[i * N:(i + 1) * N] for i in range(k)])
        S = Z @ self.Tinv
        S = S + S.T
        D = np.kron(np.diag(self.mu), S)
        C = np.vstack([Z @ self.Arc[i * N:(i + 1) * N] for i in range(k)]).T
        return Z, ZA + ZA.T, C, D

    def riccati_data(self, st, chi):
        """(A~, R, Q) of the Riccati inequality at chi, or None where F(chi) is not positive
        definite or A~ is not Hurwitz (then no consensus block exists)."""
        _, E, C, D = st
        try:
            L = np.linalg.cholesky(chi * D - E)
        except np.linalg.LinAlgError:
            return None
        Y1 = sla.solve_triangular(L, self.Acr.T, lower=True)
        Y2 = sla.solve_triangular(L, C.T, lower=True)
        At = self.Acc + Y1.T @ Y2
        if not np.all(np.isfinite(At)) or np.linalg.eigvals(At).real.max() >= 0:
            return None
        R, Q = Y1.T @ Y1, Y2.T @ Y2
        return At, (R + R.T) / 2, (Q + Q.T) / 2

    def consensus_block(self, st, chi, strictness=STRICTNESS, x_scale=None, data=None):
        """X_c of the Riccati equation at chi, or None where none exists. Q is enlarged by
        ``strictness`` ||Q|| I, or, given the scale of X_c (``x_scale``), by
        ``strictness`` ||A~|| x_scale I, and X_c is then refined to a residual below a tenth
        of that. ``data``: :meth:`riccati_data` at chi, if at hand."""
        data = data or self.riccati_data(st, chi)
        if data is None:
            return None
        At, R, Q = data
        ref = norm_2(Q) if x_scale is None else norm_2(At) * x_scale
        slack = strictness * max(ref, np.finfo(float).tiny)
        return _bounded_real_riccati(At, R, Q + slack * np.eye(self.N),
                                     None if x_scale is None else slack)

    def least_chi(self, st, lo, hi, tol):
        """The least chi in (lo, hi] (hi feasible) with a consensus block, to ``tol``."""
        while hi > lo * (1 + tol):
            mid = math.sqrt(lo * hi)
            if self.consensus_block(st, mid) is None:
                lo = mid
            else:
                hi = mid
        return hi


def _bounded_real_riccati(A, R, Q, slack=None, steps=6):
    """The stabilising X > 0 of A^T X + X A + X R X + Q = 0 (R, Q >= 0, A Hurwitz), or None;
    with ``slack``, refined until its residual is below slack / 10 (so that the inequality
    keeps most of the slack Q was enlarged by), or None.

    From the stable invariant subspace of the Hamiltonian [[A, k R], [-Q / k, -A^T]] with
    k = sqrt(||Q|| / ||R||) (X = k X' balances the quadratic and the constant terms), then
    Newton steps (A + R X)^T D + D (A + R X) = -residual."""
    N = A.shape[0]
    k = math.sqrt(norm_2(Q) / max(norm_2(R), np.finfo(float).tiny))
    H = np.block([[A, k * R], [-Q / k, -A.T]])
    ev = np.linalg.eigvals(H)
    # an eigenvalue on the imaginary axis (to rounding): the bounded-real condition fails
    if np.abs(ev.real).min() <= 1e-9 * np.abs(ev).max():
        return None
    try:
        _, Zs, dim = sla.schur(H, output="real", sort="lhp")
    except (np.linalg.LinAlgError, ValueError) as exc:     # eigenvalues on the axis: no solution
        reraise_input_error(exc)
        return None
    if dim != N:
        return None
    U1, U2 = Zs[:N, :N], Zs[N:, :N]
    if np.linalg.cond(U1) > 1e12:
        return None
    X = k * np.linalg.solve(U1.T, U2.T).T
    if norm_2(X - X.T) > 1e-8 * norm_2(X):    # not the Lagrangian subspace: no solution
        return None
    X = (X + X.T) / 2
    for _ in range(steps if slack is not None else 0):
        if not np.all(np.isfinite(X)):
            return None
        res = A.T @ X + X @ A + X @ R @ X + Q
        res = (res + res.T) / 2
        if norm_2(res) <= slack / 10:
            break
        Acl = A + R @ X
        try:
            D = sla.solve_continuous_lyapunov(Acl.T, -res)
        except (np.linalg.LinAlgError, ValueError) as exc:
            reraise_input_error(exc)
            return None
        X = X + (D + D.T) / 2
    else:
        if slack is not None:
            return None
    if np.linalg.eigvals(A + R @ X).real.max() >= 0 or np.linalg.eigvalsh(X).min() <= 0:
        return None
    return X


def _feasible_bracket(elim, st, start, limit):
    """(lo, hi): hi = start 2^k the first (up to limit) with a consensus block and lo = hi / 2
    (or ``start`` itself, below which nothing is sought); where ``start`` has one already,
    hi = start 2^-k the last with one before one without (lo, at most :data:`MAX_HALVINGS`
    halvings). None where no chi up to limit has one."""
    chi = start
    if elim.consensus_block(st, chi) is not None:
        for _ in range(MAX_HALVINGS):
            if elim.consensus_block(st, chi / 2) is None:
                break
            chi /= 2
        return chi / 2, chi
    while chi <= limit:
        chi *= 2
        if elim.consensus_block(st, chi) is not None:
            return max(start, chi / 2), chi
    return None


def _search(elim, threshold, limit, thetas=THETAS):
    """(theta, chi, its setup) with the least bisected chi over the angles tried: each angle
    is first tested just below the best chi so far (one Riccati solve) and bisected only if
    it is better; where the smallest angle is best, smaller ones follow; then the best
    angle's neighbours are bisected in log(theta). With one angle, only that one."""
    best = (None, math.inf, None)
    tried = {}

    def trial(theta):
        """Keeps (theta, chi, setup) as the best where it is; returns its chi."""
        nonlocal best
        st = elim.setup(elim.z_matrix(theta))
        top = best[1] / (1 + SEARCH_TOL) if best[1] < math.inf else None
        if top is not None:
            if top <= threshold or elim.consensus_block(st, top) is None:
                return math.inf
            c = elim.least_chi(st, threshold, top, SEARCH_TOL)
        else:
            br = _feasible_bracket(elim, st, threshold, limit)
            if br is None:
                return math.inf
            c = elim.least_chi(st, *br, SEARCH_TOL)
        if c < best[1]:
            best = (theta, c, st)
        return c

    for theta in thetas:
        tried[theta] = trial(theta)
    if best[0] is None or len(thetas) == 1:
        return best
    # the smallest angle best: smaller ones, a third each, while they do better
    while best[0] == min(tried) and best[0] > MIN_THETA:
        theta = best[0] / 3
        tried[theta] = trial(theta)
        if best[0] != theta:
            break
    order = sorted(tried)
    i = order.index(best[0])
    for j in (i - 1, i + 1):
        if 0 <= j < len(order):
            trial(math.sqrt(order[j] * best[0]))
    return best


def _slope_offset(T, Z, chi, LS):
    """(C, E): C = chi LS (x) (Z T^{-1} + T^{-1} Z) for the exact inverse of the float T, as
    a three-term multi-float, and an entrywise bound E on |C - C_true|. T^{-1} is formed in
    triple-double (:func:`lmi.proofs.formation.inverse_dd`), the symmetric sum in three-term
    multi-float, and each Kronecker product of its terms with those of chi LS error-free
    (:func:`ocp.multifloat.two_prod`). E carries the inverse's entrywise distance D through
    Z, the product's splitting bound, the sum's and the final renormalisation's truncation,
    and what underflow adds: no rounding to double, whose u |C| the consensus block's Schur
    complement inherits through the fast block on the larger grids."""
    n = T.shape[0]
    R, D = inverse_dd(T)
    P = mf_matmul(Z, R, 3)
    S = tuple(upper_mirrored(q) for q in mf_add(P, mf_transpose(P), 3))
    # |Z (T^{-1} - R)| <= |Z| D, and its transpose for T^{-1} Z (T and Z symmetric)
    ZD = times_abs(np.abs(Z), D)
    e_S = (ZD + ZD.T + 2 * 2.0 ** -130 * n * np.abs(Z).max() * np.abs(R[0]).max()
           + MULTIFLOAT_REL * (np.abs(P[0]) + np.abs(P[0].T))) * (1 + 8 * U)
    cl = two_prod(float(chi), np.asarray(LS, dtype=float))
    ones_n, ones_m = np.ones((n, n)), np.ones(LS.shape)
    parts = []
    for a in cl:
        if not np.any(a):
            continue
        big_a = np.kron(a, ones_n)
        for b in S:
            if np.any(b):
                parts.extend(two_prod(big_a, np.kron(ones_m, b)))
    C = multifloat(tuple(parts), 3, renormalise=True)
    C = tuple(upper_mirrored(q) for q in C)
    E = (np.kron(np.abs(cl[0]) + np.abs(cl[1]), e_S) + MULTIFLOAT_REL * np.abs(C[0])
         + UNDERFLOW_BOUND) * (1 + 8 * U)
    return C, E


def _proof(problem, design, T, Z, Y, chi):
    """lmi.proofs.verify's verdict that X = I (x) Z + 1 1^T (x) Y > 0 and W^T X + X W < 0 at chi for
    W^(chi) of the float T: in the consensus basis S = S_m (x) I, where the coupling
    chi X M = chi L_1 (x) Z T^{-1} vanishes on the consensus block exactly, as the offset
    C = chi S^T (L_1 (x) (Z T^{-1} + T^{-1} Z)) S with its formation bounded, and W_0 within
    its rounding bound of the design's (:func:`lmi.proofs.formation.drift_rounding`); where
    L_1 has no exact integer basis, on W^(chi) formed error-free."""
    m = problem.m
    X = (np.kron(np.eye(m), Z), np.kron(np.ones((m, m)), Y))
    # X > 0 from its two blocks Z and Z + m Y: the consensus block sits far below ||Z||
    vx = consensus_definite(Z, Y, m)
    f = consensus_basis_factor(design.L1)
    if f is None:
        W, err = w_parts(coupling_parts(problem, design, [T] * m), chi)
        return lyapunov_verdict(W, X, W_error=err, x_verdict=vx)
    Sm, LS = f
    C, E = _slope_offset(T, Z, chi, LS)
    _, W0, E0 = drift_rounding(problem, design)      # W_0 exactly, as a multi-float
    return lyapunov_verdict(W0, X, offset=C, offset_error=E, W_error=E0, basis=Sm,
                            x_verdict=vx)


def _proven_above(problem, design, T, elim, st, chi):
    """(c, verdict, Y) at the first of chi (1 + :data:`PROOF_OFFSETS`) whose Lyapunov matrix
    I (x) Z + 1 1^T (x) Y (Z = st[0]) is proven; else (None, the last verdict or None,
    None)."""
    Z, last = st[0], None
    for off in PROOF_OFFSETS:
        c = chi * (1 + off)
        data = elim.riccati_data(st, c)       # one factorisation for every strictness
        X0 = elim.consensus_block(st, c, data=data)
        if X0 is None:
            continue
        scale = norm_2(X0)
        Xc = next((x for x in (elim.consensus_block(st, c, e, scale, data)
                               for e in PROOF_STRICTNESS) if x is not None), None)
        if Xc is None:
            continue
        Y = (Xc - Z) / problem.m
        v = _proof(problem, design, T, Z, Y, c)
        if v.holds is True:
            return c, v, Y
        last = v
    return None, last, None


def consensus_lyapunov(problem, design, threshold, T=None, key=KEY):
    """The least chi_0 found for which X = I (x) Z + 1 1^T (x) Y proves W^(chi) Hurwitz for
    every chi >= chi_0, with T_j = T for every leader (the paper's T by default); see the
    module for the equation and the proof.

    Parameters
    ----------
    problem : ocp.PatternProblem
    design : ocp.observer.ObserverDesign
    threshold : float
        The design's exact (bisected) threshold: the search starts there.
    T : (N, N) array, optional
        A common Lyapunov matrix of the design (default: the paper's T of eq. 11).
    key : str
        The rung's key in the ladder.

    Returns
    -------
    lmi.rung.RungResult
        ``certified`` only when the three parts of the proof hold; ``checks`` holds theta,
        the bisected chi, the verdicts and the Lyapunov matrix's parts ``Z`` and ``Y`` are
        in ``checks["Z"]`` and ``Y``.
    """
    t0 = clock.now()
    m = problem.m
    T = design.T if T is None else np.asarray(T, dtype=float)
    T_list = [T] * m

    def result(chi, ok, why, solver_status, checks=None, Y=None, status=RungStatus.FAILED,
               restriction=None):
        eff = effective_gain(chi, T_list) if chi is not None else None
        return RungResult(key, chi, eff, ok, clock.now() - t0, why, solver=_SOLVER,
                          status=status, restriction=restriction, T_list=T_list, Y=Y,
                          checks=checks or {}, solver_status=solver_status)

    why = laplacian_exactly_psd(design.L1)
    if why is not None:
        return result(None, False, why + ": X M = L_1 (x) Z T^{-1} is not known to be >= 0",
                      "not attempted", status=RungStatus.NOT_RUN)
    if not threshold or threshold <= 0:
        return result(None, False, "no positive threshold to start the search at",
                      "not attempted", status=RungStatus.NOT_RUN)
    elim = _Elimination(problem, design, T)
    # for T = t I every angle gives Z = c I: one matrix, whatever its scale
    single = scalar_multiple_of_identity(T)
    restriction = SCALAR_RESTRICTION if single else RESTRICTION
    theta, chi, st = _search(elim, threshold, threshold * 1e12,
                             (math.pi / 2,) if single else THETAS)
    if theta is None:
        return result(None, False, "no Riccati solution up to 1e12 x the threshold at any "
                      "angle tried", "no solution")
    chi = elim.least_chi(st, chi / (1 + 2 * SEARCH_TOL), chi, FINAL_TOL)
    Z = st[0]
    slope = slope_verdict(T, Z)
    checks = {"theta": theta, "bisected_chi": chi, "slope_proof": slope.as_dict(), "Z": Z}
    if slope.holds is not True:
        return result(chi, False, f"T Z + Z T > 0 not proven ({slope.detail})",
                      "slope not proven", checks)
    c, v, Y = _proven_above(problem, design, T, elim, st, chi)
    if v is not None and v.holds is True:
        checks.update(proof=v.as_dict(), verdict=v)
        family = SCALAR_RESTRICTION if single else f"{RESTRICTION} with theta = {theta:.4g}"
        return result(c, True, (
            f"one Lyapunov matrix I (x) Z + 1 1^T (x) Y, {family}, proven at chi = "
            f"{c:.6g} by lmi.proofs.verify ({v.precision}); T Z + Z T > 0 ({slope.precision}) "
            "makes it hold for every larger chi"),
            f"least chi found, restricted to {restriction}", checks, Y,
            status=RungStatus.RESTRICTED, restriction=restriction)
    detail = ("no Riccati solution at the offsets tried" if v is None
              else f"{v.precision}: {v.detail or 'undecided'}")
    return result(None, False, (
        f"the Lyapunov inequality is not proven at up to {1 + PROOF_OFFSETS[-1]:g} x the "
        f"bisected chi {chi:.6g} ({detail})"), "not proven", checks)


#: The restriction of the common-T co-design solved here (``chi.certificate.*.point``).
IDENTITY_RESTRICTION = "T = I"


def identity_codesign(problem, design, start, key="codesign_common"):
    """The common-T co-design restricted to T = I: the least chi found for which
    X = I (x) I + 1 1^T (x) Y proves W^(chi) Hurwitz for every larger chi, with T_j = I for
    every leader, by the Riccati elimination of :func:`consensus_lyapunov` (one scalar
    search) instead of the co-design's Newton system in T and Y.

    At T = I the co-design's LMI (:func:`lmi.ladder.codesign.codesign`, P = I (x) T + 1 1^T (x) Y,
    T >= I) is this module's inequality with Z = T = I, and the effective gain
    chi lambda_max(T^{-1}) is chi. Within the Lyapunov matrices I (x) I + 1 1^T (x) Y no
    common T does better: where one proves W^(chi) Hurwitz for T with effective gain
    g = chi lambda_max(T^{-1}), L_1 (x) (g I - chi T^{-1}) >= 0, so the same X proves it for
    T = I at chi = g.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
        The paper's observer, whose F_j, C_j and K the co-design keeps.
    start : float
        Where the search for the least chi begins (it halves below it where it is feasible,
        and doubles above it where not), e.g. the paper design's effective gain at its exact
        threshold.
    key : str
        The rung's key in the ladder.

    Returns
    -------
    lmi.rung.RungResult
        As :func:`consensus_lyapunov`, keyed ``key``, restricted to
        :data:`IDENTITY_RESTRICTION`.
    """
    r = consensus_lyapunov(problem, design, start, T=np.eye(problem.N), key=key)
    return r.but(solver_status=(f"least chi found, restricted to {IDENTITY_RESTRICTION} and "
                                f"{SCALAR_RESTRICTION}"),
                 restriction=IDENTITY_RESTRICTION, reason=f"{IDENTITY_RESTRICTION}: {r.reason}")
