"""Structure-exploiting interior point for the co-design LMI of the chi ladder.

The co-design SDP of :func:`lmi.chi.codesign` has few variables (one symmetric
T_j per leader and chi) and one large LMI. Clarabel works on the KKT system of
the svec'd cone, a dense block of dimension m(n+m)(m(n+m)+1)/2 (6328 on
paper_3x3), factorised every iteration. A barrier method needs only the Newton
system in the variables, whose Hessian

    H[u, v] = tr(Y A(u) Y A(v)),   Y = (-M(x) - eps I)^{-1},

is assembled here block by block from Kronecker products of N x N blocks of
G Y G^T, G Y and Y, where M(x) = sum_j (E_j^T T_j G_j + G_j^T T_j E_j) - chi c L~,
G_j = (Abar - F_j C_j) E_j + E_j K, E_j the j-th block-row selector, L~ = L_1 (x) I.

The method (Boyd & Vandenberghe, Convex Optimization, Sec. 11.3): minimise
t chi - logdet(-M - eps I) - sum_g logdet(T_g - I) - log chi - sum_g log(tau - tr T_g)
by damped Newton steps, t <- mu t, until the duality-gap bound nu / t is below ``tol``
times chi (the trace bound tau keeps the homogeneous feasible set bounded; a last
centring that stalls is reported, since the gap bound then does not hold).
It starts from the paper's own T (scaled to T >= I), which is strictly feasible
whenever the fixed-T LMI is. With a common T the Lyapunov matrix may carry the
consensus term 1 1^T (x) Y (``consensus_term``): Y is one more variable whose blocks
are the per-pair blocks summed over both leaders, with barriers for T + m Y > 0 and
tr(T + m Y) <= tau. The solver's word is not trusted: the result is
certified by :func:`lmi.chi.certify` like every other rung.
"""

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.linalg.lapack import dpotrf as _potrf, dpotri as _potri
from threadpoolctl import threadpool_limits

from ocp.errors import NumericalFailure
from ocp.observer import consensus_basis, leader_error_dynamics
from ocp.settings import DEFAULTS

__all__ = ["codesign_barrier", "codesign_scaled_barrier", "BarrierError", "BarrierTooLarge",
           "BarrierProblem",
           "scalar_lmi_barrier", "ScalarLMIResult"]


class BarrierError(NumericalFailure):
    """The barrier method has no strictly feasible start, or the problem is too large for it."""


class BarrierTooLarge(BarrierError):
    """The co-design's Newton system or its Kronecker workspace exceeds the limits;
    ``variables`` and ``workspace_bytes`` say by how much."""

    def __init__(self, message, variables, workspace_bytes):
        super().__init__(message)
        self.variables, self.workspace_bytes = variables, workspace_bytes


#: Largest Kronecker workspace (m^2 N^4 doubles, twice) and Newton system accepted.
MAX_HESSIAN_BYTES = DEFAULTS.barrier_max_hessian_bytes
MAX_NEWTON_DIM = DEFAULTS.barrier_max_newton_dim


def _svec_pairs(N, iu):
    """Flat positions (a N + b, b N + a) of each svec coordinate (a, b) in vec(X), and the
    weight 1/2 of a diagonal coordinate (whose two positions coincide)."""
    a, b = iu
    return a * N + b, b * N + a, np.where(a == b, 0.5, 1.0)


def _svec_indices(N, iu, layout="pq,rs"):
    """Flat indices and weights giving S^T K S (flattened) from a flattened N^2 x N^2 K.

    ``layout`` "pq,rs": K[(p, q), (r, s)] (a Kronecker product's own layout);
    "pr,qs": the same numbers stored as M[(p, r), (q, s)].
    """
    a, b = iu
    n2 = N * N
    pairs = ((a, b), (b, a))                         # the two entries of each svec coordinate
    idx = []
    for (p_, q_) in pairs:
        for (r_, s_) in pairs:
            P, Q, R, S = p_[:, None], q_[:, None], r_[None, :], s_[None, :]
            if layout == "pq,rs":
                idx.append(((P * N + Q) * n2 + (R * N + S)).ravel())
            else:
                idx.append(((P * N + R) * n2 + (Q * N + S)).ravel())
    wd = _svec_pairs(N, iu)[2]
    return idx, (wd[:, None] * wd[None, :]).ravel()


def _svec_gather(K, flat):
    """Rows of K (each a flattened N^2 x N^2 matrix) restricted to svec: S^T K S, flattened."""
    idx, w = flat
    return (np.take(K, idx[0], axis=1) + np.take(K, idx[1], axis=1) + np.take(K, idx[2], axis=1)
            + np.take(K, idx[3], axis=1)) * w


def _sym_kron_index(N, iu):
    """Flat positions in an N x N block of the index pairs that :func:`_sym_kron_svec`
    combines, and the svec weights."""
    a, b = iu
    w = np.where(a == b, 0.5, 1.0)

    def flat(x, y):
        return (x[:, None] * N + y[None, :]).ravel()

    pairs = ((flat(a, a), flat(b, b)), (flat(a, b), flat(b, a)),
             (flat(b, a), flat(a, b)), (flat(b, b), flat(a, a)))
    return pairs, (w[:, None] * w[None, :]).ravel()


def _sym_kron_svec(U, V, index):
    """S^T K S for a batch of K[(p, q), (r, s)] = U[p, r] V[q, s], without forming K.

    U, V : (B, N, N); returns (B, n_s^2) in the svec coordinates (the upper triangle, with
    weight 1/2 on each diagonal coordinate): the four entries of K that each pair of svec
    coordinates (p, q), (r, s) collects, U[p,r] V[q,s] + U[p,s] V[q,r] + U[q,r] V[p,s]
    + U[q,s] V[p,r], gathered straight from the N x N blocks (``index`` from
    :func:`_sym_kron_index`).
    """
    pairs, w = index
    Uf, Vf = U.reshape(U.shape[0], -1), V.reshape(V.shape[0], -1)
    out = np.take(Uf, pairs[0][0], axis=1) * np.take(Vf, pairs[0][1], axis=1)
    for iu_, iv_ in pairs[1:]:
        out += np.take(Uf, iu_, axis=1) * np.take(Vf, iv_, axis=1)
    return out * w


def _newton_step(H, g):
    """-H^{-1} g by Cholesky; where rounding makes H numerically indefinite near the end of
    the path, the least-squares (minimum-norm) solution with singular values below
    eps * dim * max cut off, as numpy's lstsq does, from the symmetric eigendecomposition
    (H is symmetric, so its singular values are |eigenvalues|: the same solution at a
    third of the cost of an SVD)."""
    try:
        return -sla.cho_solve(sla.cho_factor(H), g)
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(H)
    keep = np.abs(w) > np.finfo(float).eps * H.shape[0] * np.abs(w).max()
    return -(V[:, keep] @ ((V[:, keep].T @ g) / w[keep]))


def _chol_ok(X):
    try:
        np.linalg.cholesky(X)
        return True
    except np.linalg.LinAlgError:
        return False


def codesign_barrier(problem, design, per_leader=True, *, consensus_term=None, tol=1e-7, mu=50.0,
                     max_newton=600, margin=1e-7, trace_factor=1e4, max_seconds=None):
    """Minimal chi with T_j >= I and the co-design LMI, by a Newton barrier method.

    Same problem, scaling and margin as :func:`lmi.chi.codesign`; see the module
    docstring for the method. ``tol``: stop when the duality-gap bound nu / t is
    below tol * chi; ``mu``: factor on t per centring; ``max_newton``: Newton steps in
    all; ``margin``: strictness of the LMI (scaled units, as in
    :func:`lmi.chi.codesign`); ``trace_factor``: tr(T_g) <= trace_factor * tr(T_0)
    keeps the homogeneous feasible set bounded. BLAS runs on one thread: the matrices are
    small (N x N blocks, a Newton system of 1 + m N (N + 1) / 2), and a contended second
    thread slows such Cholesky factorisations down rather than up.
    Returns ``(chi, T_list, status, info)`` with status "converged" (last centring
    reached, so chi is within nu / t of the optimum), "stalled" (the last centring
    stopped without progress at working precision: chi is feasible, its optimality is
    not proven), "max_newton" or "time budget" (``max_seconds`` reached; the iterate is
    strictly feasible, not optimal);
    raises :class:`BarrierError` without a strictly feasible start.

    ``consensus_term`` (common T only; default: on for a common T): the Lyapunov
    matrix is P = I (x) T + 1 1^T (x) Y with Y a further symmetric variable, so
    V = e^T P e is no longer block diagonal. The LMI stays linear because
    P blkdiag(T^{-1}) (L_1 (x) I) = L_1 (x) I + (1 1^T L_1) (x) (Y T^{-1}) = L_1 (x) I
    (1^T L_1 = 0); P > 0 iff T > 0 and T + m Y > 0, which gets its own barrier.
    ``info["Y"]`` is Y.
    """
    if consensus_term is None:
        consensus_term = not per_leader
    if consensus_term and per_leader:
        raise ValueError("consensus_term needs a common T (per leader the LMI would be bilinear)")
    with threadpool_limits(limits=1):
        return _barrier(problem, design, per_leader, consensus_term, tol, mu, max_newton, margin,
                        trace_factor, max_seconds)


def _barrier(problem, design, per_leader, use_y, tol, mu, max_newton, margin, trace_factor,
             max_seconds=None):
    """The barrier iteration of :func:`codesign_barrier`."""
    t_start = time.perf_counter()
    deadline = t_start + max_seconds if max_seconds else None
    bp = BarrierProblem(problem, design, per_leader, use_y, margin)
    chi, Ts, Y = bp.feasible_start()
    # the LMI is homogeneous in (T, chi), so its feasible set is unbounded and the barrier
    # has no minimiser; tr(T_g) <= tau bounds it (reported when active at the end)
    bp.tau = trace_factor * float(np.trace(Ts[0]))
    bp.tau_z = bp.tau   # tr(T + m Y) <= tau_z, as loose as the bound on T (Y = 0 at the start)
    if deadline is not None and time.perf_counter() > deadline:   # the start is all there is
        info = {"trace_bound_slack": bp.trace_slack(Ts, Y), "stalled_centrings": 0,
                "final_newton_decrement": float("inf"), "newton_steps": 0, "outer_iterations": 0,
                "gap_bound": None, "trace": [], "seconds": time.perf_counter() - t_start,
                "Y": Y}
        return float(chi), [(T + T.T) / 2 for T in (Ts if per_leader else Ts * bp.m)], \
            "time budget", info
    t = bp.initial_t(chi, Ts, Y)
    chi_start = chi
    newton, status, outer, trace, stalls = 0, "max_newton", 0, [], 0
    dec = np.inf
    while newton < max_newton:
        if deadline is not None and time.perf_counter() > deadline:
            status = "time budget"
            break
        chi, Ts, Y, dec, steps, stalled = bp.centre(chi, Ts, Y, t, max_newton - newton, deadline)
        newton += steps
        stalls += stalled
        outer += 1
        trace.append((t, chi, newton, dec))
        # relative gap; absolute against the start's chi when the optimum is ~0 (Hurwitz at chi = 0)
        if dec > 0.25 and deadline is not None and time.perf_counter() + bp.newton_seconds > deadline:
            status = "time budget"      # the centring was cut short by the budget
            break
        if bp.nu / t <= tol * max(chi, 1e-6 * chi_start):
            # the gap bound nu / t holds near the central path only (Newton decrement < 1/2)
            status = "converged" if dec <= 0.25 else "stalled"
            break
        t *= mu
    info = {"trace_bound_slack": bp.trace_slack(Ts, Y),
            "stalled_centrings": stalls, "final_newton_decrement": float(dec),
            "newton_steps": newton, "outer_iterations": outer, "gap_bound": bp.nu / t,
            "trace": trace, "seconds": time.perf_counter() - t_start,
            "Y": None if Y is None else (Y + Y.T) / 2}
    T_list = [(T + T.T) / 2 for T in (Ts if per_leader else Ts * bp.m)]
    return float(chi), T_list, status, info


class BarrierProblem:
    """The co-design LMI in barrier form: its data, the barrier objective, its Newton system
    and one centring step; :func:`codesign_barrier` drives it along the central path.

    Variables: chi, then svec(T_g) for each group g (one per leader, or one common T), then
    svec(Y) for the consensus term. The LMI matrix is M(chi, T, Y) = sum_j E_j^T T_j G_j + its
    transpose (+ the Y term) - chi Lt, all in the scaled units of :func:`lmi.chi.codesign`;
    the barrier is t chi - logdet(-M - margin I) - sum logdet(T_g - I) - log chi
    - sum log(tau - tr T_g) [- logdet(T + m Y) - log(tau_z - tr(T + m Y))].
    """

    def __init__(self, problem, design, per_leader, use_y, margin):
        N, m = problem.N, problem.m
        self.N, self.m, self.n = N, m, m * N
        self.design, self.per_leader, self.use_y, self.margin = design, per_leader, use_y, margin
        self.groups = m if per_leader else 1
        p = N * (N + 1) // 2
        self.nv = 1 + self.groups * p + (p if use_y else 0)
        # per leader: all m^2 Kronecker pairs at once; common T: their sum as one GEMM (N^4)
        work = 2 * 8.0 * (m * m * N ** 4 if per_leader else 2 * N ** 4)
        if work > MAX_HESSIAN_BYTES or self.nv > MAX_NEWTON_DIM:   # before any set-up work
            raise BarrierTooLarge(
                f"too large for the barrier co-design: the Hessian needs {work / 1e9:.1f} GB of "
                f"Kronecker workspace (limit {MAX_HESSIAN_BYTES / 1e9:.0f}) and a Newton system "
                f"of {self.nv} (limit {MAX_NEWTON_DIM}); use fewer states per leader or a common T",
                self.nv, work)
        self.G, self.Lt, _ = _codesign_data(problem, design)    # G_j = block-row j; dM/dchi = -Lt
        self.grp = np.arange(m) if per_leader else np.zeros(m, dtype=int)
        self.iu = np.triu_indices(N)
        self.p = p = self.iu[0].size
        self.flat = _svec_indices(N, self.iu)
        self.kron_index = _sym_kron_index(N, self.iu) if per_leader else None
        self.flat_m = _svec_indices(N, self.iu, layout="pr,qs") if not per_leader else None
        self.j1, self.j2, self.wdiag = _svec_pairs(N, self.iu)
        self.e_trace = self.svec_sum(np.eye(N))          # derivative of tr(T) along svec
        ny = p if use_y else 0                           # Y's svec coordinates come last
        self.sy = slice(1 + self.groups * p, 1 + self.groups * p + ny)
        self.nu = (self.n + self.groups * N + 1 + self.groups
                   + (N + 1 if use_y else 0))                               # barrier parameter
        self.Gsum = self.G.reshape(m, N, self.n).sum(axis=0)                # G_S = sum_j G_j
        self.tau = self.tau_z = None
        self.newton_seconds = 0.0

    def svec_sum(self, X):
        """S^T vec(X): the derivative along each svec coordinate of tr(X^T dT)."""
        x = X.reshape(-1)
        return (x[self.j1] + x[self.j2]) * self.wdiag

    def unsvec(self, v):
        """The symmetric matrix whose svec coordinates (upper triangle) are v."""
        X = np.zeros((self.N, self.N))
        X[self.iu] = v
        return X + np.triu(X, 1).T

    def build_M(self, chi, Ts, Y=None):
        """The LMI matrix M(chi, T, Y) (negative definite where feasible)."""
        N, m, n, G = self.N, self.m, self.n, self.G
        M = np.zeros((n, n))
        for j in range(m):
            TG = Ts[self.grp[j]] @ G[j * N:(j + 1) * N]
            M[j * N:(j + 1) * N] += TG
        if Y is not None:   # (1 1^T (x) Y) G = E_S^T Y G_S, E_S = 1^T (x) I
            M += np.tile(Y @ self.Gsum, (m, 1))
        M = M + M.T - chi * self.Lt
        return M

    def feasible_start(self):
        """The paper's T (eq. 11, the Lyapunov matrix of the summed leader error dynamics, so
        the LMI's consensus block is a negative multiple of I) scaled to lambda_min 1.001, and
        twice the smallest power of two chi that makes the LMI strictly feasible for it."""
        N, n, margin = self.N, self.n, self.margin
        T0 = self.design.T
        lam = np.linalg.eigvalsh(T0)
        T0 = T0 * (1.001 / lam[0])
        Ts = [T0.copy() for _ in range(self.groups)]
        Y = np.zeros((N, N)) if self.use_y else None
        M0 = self.build_M(0.0, Ts)
        Uc = consensus_basis(self.design.L1, N)[0]
        if np.linalg.eigvalsh(Uc.T @ M0 @ Uc).max() >= -margin:
            raise BarrierError("no strictly feasible start: the paper's T does not make the "
                               "consensus block negative definite")
        chi = 1.0
        while not _chol_ok(-self.build_M(chi, Ts) - margin * np.eye(n)):
            chi *= 2.0
            if chi > 1e30:
                raise BarrierError("no strictly feasible start found for chi up to 1e30")
        return chi * 2.0, Ts, Y

    def _slacks(self, Ts, Y):
        slack = [self.tau - np.trace(T) for T in Ts]
        if Y is not None:   # tr(T + m Y) <= tau_z bounds Y (T + m Y > 0 bounds it below)
            slack.append(self.tau_z - np.trace(Ts[0]) - self.m * np.trace(Y))
        return slack

    def trace_slack(self, Ts, Y):
        """The trace bounds' smallest relative slack (near 0: the bound is active)."""
        slacks = [(self.tau - np.trace(T)) / self.tau for T in Ts]
        if self.use_y:
            slacks.append((self.tau_z - np.trace(Ts[0]) - self.m * np.trace(Y)) / self.tau_z)
        return float(min(slacks))

    def phi(self, chi, Ts, t, Y=None):
        """The barrier objective; inf outside the strictly feasible set."""
        N, m = self.N, self.m
        F = -self.build_M(chi, Ts, Y) - self.margin * np.eye(self.n)
        try:
            c = np.linalg.cholesky(F)
            zs = [np.linalg.cholesky(T - np.eye(N)) for T in Ts]
            zy = np.linalg.cholesky(Ts[0] + m * Y) if Y is not None else np.eye(1)
        except np.linalg.LinAlgError:
            return np.inf
        slack = self._slacks(Ts, Y)
        if chi <= 0 or min(slack) <= 0:
            return np.inf
        return (t * chi - 2 * np.log(np.diag(c)).sum()
                - sum(2 * np.log(np.diag(z)).sum() for z in zs) - np.log(chi)
                - sum(np.log(sl) for sl in slack) - 2 * np.log(np.diag(zy)).sum())

    def newton_system(self, chi, Ts, t, Yv=None):
        """Gradient and Hessian of the barrier objective at (chi, T[, Y]); the seconds it took
        are kept in ``newton_seconds`` (the cost estimate of the next step)."""
        t0 = time.perf_counter()
        F = -self.build_M(chi, Ts, Yv) - self.margin * np.eye(self.n)
        Y = np.linalg.inv(F)
        Y = (Y + Y.T) / 2
        g = np.zeros(self.nv)
        H = np.zeros((self.nv, self.nv))
        blocks = self._lmi_terms(g, H, chi, t, Y)
        self._t_barrier_terms(g, H, Ts)
        if Yv is not None:
            self._y_terms(g, H, Ts, Yv, blocks)
        H[1:, 0] = H[0, 1:]
        H = (H + H.T) / 2
        self.newton_seconds = time.perf_counter() - t0
        return g, H

    def _lmi_terms(self, g, H, chi, t, Y):
        """t chi - log chi - logdet(-M): the chi and T blocks (Y = F^{-1})."""
        N, m, p, G, Lt = self.N, self.m, self.p, self.G, self.Lt
        GY = G @ Y                                   # block (j, k): G_j Y E_k^T
        GYG = GY @ G.T
        # chi: d(-logdet F)/dchi = -tr(Y Lt); Hessian tr(Y Lt Y Lt)
        YL = Y @ Lt
        g[0] = t - np.trace(YL) - 1.0 / chi
        H[0, 0] = np.sum(YL * YL.T) + 1.0 / chi ** 2
        YLY = YL @ Y
        Pb = GY.reshape(m, N, m, N).transpose(0, 2, 1, 3)          # P[j,k] = G_j Y E_k^T
        Qb = GYG.reshape(m, N, m, N).transpose(0, 2, 1, 3)
        Rb = Y.reshape(m, N, m, N).transpose(0, 2, 1, 3)
        GYLY = (G @ YLY).reshape(m, N, m, N)
        for j in range(m):
            a = self.grp[j]
            sl = slice(1 + a * p, 1 + (a + 1) * p)
            # gradient wrt T_a: 2 E_j Y G_j^T = 2 P[j,j]^T
            g[sl] += self.svec_sum(2 * Pb[j, j].T)
            # chi cross term: E_j Y Lt Y G_j^T + G_j Y Lt Y E_j^T, times -1 (dM/dchi = -Lt)
            Wj = GYLY[:, :, j, :][j]
            H[0, sl] -= self.svec_sum(Wj + Wj.T)
        # H_jk = kron(P_kj^T, P_jk) + kron(R_jk, Q_jk) + kron(Q_jk, R_jk) + kron(P_jk, P_kj^T);
        # on symmetric directions kron(A, B) and kron(B, A) agree (vec(X^T) = vec(X)), so
        # two Kronecker products suffice; all pairs at once, then the svec entries gathered
        PkjT = Pb.transpose(1, 0, 3, 2)
        if self.per_leader:
            Hs = 2.0 * (_sym_kron_svec(PkjT.reshape(m * m, N, N), Pb.reshape(m * m, N, N),
                                       self.kron_index)
                        + _sym_kron_svec(Rb.reshape(m * m, N, N), Qb.reshape(m * m, N, N),
                                         self.kron_index))
            Hs = Hs.reshape(m, m, p, p)
            H[1:1 + m * p, 1:1 + m * p] += Hs.transpose(0, 2, 1, 3).reshape(m * p, m * p)
        else:
            # sum_jk U_jk[p, r] V_jk[q, s] = (U~^T V~)[(p, r), (q, s)], U~ = [vec U_jk]_jk
            Msum = 2.0 * (PkjT.reshape(m * m, -1).T @ Pb.reshape(m * m, -1)
                          + Rb.reshape(m * m, -1).T @ Qb.reshape(m * m, -1))
            H[1:1 + p, 1:1 + p] += _svec_gather(Msum.reshape(1, -1), self.flat_m).reshape(p, p)
        return Pb, Qb, Rb, GYLY

    def _t_barrier_terms(self, g, H, Ts):
        """-logdet(T_g - I) - log(tau - tr T_g) for each group."""
        N, p, e_trace = self.N, self.p, self.e_trace
        for a in range(self.groups):
            Zi = np.linalg.inv(Ts[a] - np.eye(N))
            Zi = (Zi + Zi.T) / 2
            sl = slice(1 + a * p, 1 + (a + 1) * p)
            g[sl] -= self.svec_sum(Zi)
            H[sl, sl] += _svec_gather(np.kron(Zi, Zi).reshape(1, -1), self.flat).reshape(p, p)
            # -log(tau - tr T): gradient I / slack, Hessian vec(I) vec(I)^T / slack^2
            sv = self.tau - np.trace(Ts[a])
            g[sl] += e_trace / sv
            H[sl, sl] += np.outer(e_trace, e_trace) / sv ** 2

    def _y_terms(self, g, H, Ts, Yv, blocks):
        """The consensus term's blocks: Y enters as one variable with the summed selectors
        (E_S, G_S); its blocks are the sums of the per-pair blocks, P_S = sum_jk P_jk, and
        T-Y pairs use P_jS = sum_k P_jk."""
        m, p, sy, flat, e_trace = self.m, self.p, self.sy, self.flat, self.e_trace
        Pb, Qb, Rb, GYLY = blocks
        ab = slice(1, 1 + p)
        PjS, PSj = Pb.sum(axis=1), Pb.sum(axis=0)              # G_j Y E_S^T, G_S Y E_j^T
        QjS, RjS = Qb.sum(axis=1), Rb.sum(axis=1)
        PSS, QSS, RSS = PjS.sum(axis=0), QjS.sum(axis=0), RjS.sum(axis=0)
        g[sy] += self.svec_sum(2 * PSS.T)
        WS = GYLY.sum(axis=(0, 2))                              # G_S (Y Lt Y) E_S^T
        H[0, sy] -= self.svec_sum(WS + WS.T)
        KYY = 2.0 * (np.kron(PSS.T, PSS) + np.kron(RSS, QSS))
        H[sy, sy] += _svec_gather(KYY.reshape(1, -1), flat).reshape(p, p)
        # cross pairs (T via block j, Y via S): kron(P_Sj^T, P_jS) + kron(R_jS, Q_jS), summed
        KTY = 2.0 * (np.einsum("jpr,jqs->pqrs", PSj.transpose(0, 2, 1), PjS)
                     + np.einsum("jpr,jqs->pqrs", RjS, QjS))
        HTY = _svec_gather(KTY.reshape(1, -1), flat).reshape(p, p)
        H[ab, sy] += HTY
        H[sy, ab] += HTY.T
        # -logdet(T + m Y): P = I (x) T + 1 1^T (x) Y > 0 on the consensus directions
        Zy = np.linalg.inv(Ts[0] + m * Yv)
        Zy = (Zy + Zy.T) / 2
        gz = self.svec_sum(Zy)
        kz = _svec_gather(np.kron(Zy, Zy).reshape(1, -1), flat).reshape(p, p)
        g[ab] -= gz
        g[sy] -= m * gz
        H[ab, ab] += kz
        H[ab, sy] += m * kz
        H[sy, ab] += m * kz
        H[sy, sy] += m * m * kz
        # -log(tau_z - tr(T + m Y)): the homogeneous direction in Y is bounded as well
        sz = self.tau_z - np.trace(Ts[0]) - m * np.trace(Yv)
        ez = np.outer(e_trace, e_trace) / sz ** 2
        g[ab] += e_trace / sz
        g[sy] += m * e_trace / sz
        H[ab, ab] += ez
        H[ab, sy] += m * ez
        H[sy, ab] += m * ez
        H[sy, sy] += m * m * ez

    def initial_t(self, chi, Ts, Y):
        """The point of the central path closest to the start in the Newton metric (its
        seconds, one Newton system and one solve, are the first step's cost estimate)."""
        t0 = time.perf_counter()
        g0, H0 = self.newton_system(chi, Ts, 0.0, Y)
        h0 = np.linalg.solve(H0, np.r_[1.0, np.zeros(self.nv - 1)])
        self.newton_seconds = time.perf_counter() - t0
        return max(-float(h0 @ g0) / float(h0[0]), self.nu / chi)

    def centre(self, chi, Ts, Y, t, max_steps, deadline=None):
        """Damped Newton on the barrier at ``t``, at most ``max_steps`` steps (and not past
        ``deadline``, a ``time.perf_counter`` value).

        Returns (chi, Ts, Y, Newton decrement, steps taken, 1 if it stalled at working
        precision else 0).
        """
        p, groups = self.p, self.groups
        dec, steps = np.inf, 0
        # a step that would end past the deadline is not begun: its cost is estimated by the
        # last one's, the first by the start's Newton system and solve (on the 7 x 7 grids one
        # step took longer than the whole budget, measured)
        last = self.newton_seconds
        while steps < max_steps:
            t_step = time.perf_counter()
            if deadline is not None and t_step + last > deadline:
                break
            g, H = self.newton_system(chi, Ts, t, Y)
            dx = _newton_step(H, g)
            dec = float(-g @ dx)
            steps += 1
            if dec / 2 <= 1e-9:
                break
            f0 = self.phi(chi, Ts, t, Y)
            step = 1.0
            dT = [self.unsvec(dx[1 + a * p:1 + (a + 1) * p]) for a in range(groups)]
            dY = self.unsvec(dx[self.sy]) if self.use_y else None
            while step > 1e-12:
                c_new = chi + step * dx[0]
                T_new = [Ts[a] + step * dT[a] for a in range(groups)]
                Y_new = Y + step * dY if self.use_y else None
                f1 = self.phi(c_new, T_new, t, Y_new)
                if f1 <= f0 - 0.25 * step * dec:
                    break
                step *= 0.5
            if step <= 1e-12 or f0 - f1 <= 1e-15 * max(1.0, abs(f0)):
                return chi, Ts, Y, dec, steps, 1     # no progress at working precision
            chi, Ts, Y = c_new, T_new, Y_new
            last = time.perf_counter() - t_step
        return chi, Ts, Y, dec, steps, 0


@dataclass(frozen=True)
class ScalarLMIResult:
    """A point of :func:`scalar_lmi_barrier`.

    ``c`` is strictly feasible (F(c) positive definite by Cholesky), so it bounds the optimum
    c* from above; ``lower_bound`` = c - tr(F^{-1} E) / tr((F^{-1} E)^2) bounds it from
    below (see :func:`scalar_lmi_barrier`). ``status``: "converged" (the bracket is within
    ``tol`` of |c|), "max_steps" or "time budget" (a feasible point; the bracket as reported)
    or "infeasible" (``c`` is None, ``reason`` says why).
    """

    c: float
    lower_bound: float
    status: str
    steps: int
    seconds: float
    reason: str = None

    @property
    def gap(self):
        """Width of the bracket [lower_bound, c] on the optimum."""
        return None if self.c is None else self.c - self.lower_bound


def _scalar_lmi_oracle(F0, k):
    """c -> (g, h) = (tr(F^{-1} E), tr((F^{-1} E)^2)) of F(c) = c E - F0, or None where the
    Cholesky factorisation fails (F(c) not positive definite).

    E selects the trailing k x k block, so with F = L L^T the block (F^{-1})_22 is
    (L_22 L_22^T)^{-1}: one Cholesky of F and one triangular inverse of order k.
    """
    n = F0.shape[0]
    sel = np.arange(n - k, n)

    def oracle(c):
        F = -F0
        F[sel, sel] += c
        L, info = _potrf(F, lower=1, clean=0, overwrite_a=1)
        if info != 0:
            return None
        Zi, info = _potri(np.ascontiguousarray(L[n - k:, n - k:]), lower=1)
        if info != 0:
            return None
        Z = np.tril(Zi) + np.tril(Zi, -1).T           # (F^{-1})_22, symmetric
        g, h = float(np.trace(Z)), float(np.sum(Z * Z))
        return (g, h) if np.isfinite(g) and np.isfinite(h) and g > 0 and h > 0 else None
    return oracle


def scalar_lmi_barrier(F0, k=None, *, tol=1e-9, max_steps=200, max_seconds=None,
                       max_doublings=200):
    """Minimal c with F(c) = c E - F0 positive definite, E = blkdiag(0, I_k): an interior point
    method in one variable.

    The LMI in one scalar variable of the Schur condition (15) and of the fixed-T condition
    (14). With S0 = F0_22 + F0_21 (-F0_11)^{-1} F0_12, F(c) > 0 iff -F0_11 > 0 and
    c I - S0 > 0, so c* = lambda_max(S0) and (F(c)^{-1})_22 = (c I - S0)^{-1} has
    eigenvalues 1 / d_i, d_i = c - lambda_i(S0). The log-det barrier's derivatives
    g = tr(F^{-1} E) = sum 1/d_i and h = tr((F^{-1} E)^2) = sum 1/d_i^2 bracket the
    distance to the optimum,

        1 / sqrt(h) <= c - c* <= g / h   (<= k / g, the duality gap at Z = F^{-1} / g),

    so every iterate is strictly feasible and carries its own bound. Each step tries
    c - 0.99 g / h (exact for a single or a repeated top eigenvalue); a trial whose Cholesky
    fails shrinks the step geometrically towards the Dikin step 1 / sqrt(h), which is
    feasible by the bracket. One step costs one Cholesky of F and one triangular inverse of
    order k: no Nesterov-Todd scaling, SVD or svec'd KKT system, which is what an SDP
    solver pays per iteration for the same LMI.

    Parameters
    ----------
    F0 : (n, n) symmetric array
    k : int, optional
        Order of the trailing block multiplied by c (default n: E = I).
    tol : float
        Stop when the bracket g / h is below ``tol * max(|c|, 1)``.
    max_steps, max_seconds : int, float
        Limits on the steps (Cholesky factorisations after the start) and on the time.
    max_doublings : int
        The feasible start is found by doubling c from max(1, ||F0||_F).

    Returns
    -------
    ScalarLMIResult
        ``c`` strictly feasible, ``lower_bound`` <= c* <= ``c``.

    Raises
    ------
    ValueError
        If F0 is not square or k is not in 1..n.

    Examples
    --------
    >>> import numpy as np
    >>> F0 = np.diag([1.0, 3.0, -2.0])
    >>> r = scalar_lmi_barrier(F0)              # c I - F0 > 0: c* = lambda_max(F0) = 3
    >>> r.status, bool(r.lower_bound <= 3.0 < r.c), bool(r.gap <= 1e-9 * 3)
    ('converged', True, True)
    >>> bool(np.linalg.eigvalsh(r.c * np.eye(3) - F0).min() > 0)
    True
    """
    t0 = time.perf_counter()
    F0 = np.asarray(F0, dtype=float)
    if F0.ndim != 2 or F0.shape[0] != F0.shape[1]:
        raise ValueError(f"F0 must be a square matrix, got shape {F0.shape}")
    F0 = (F0 + F0.T) / 2
    n = F0.shape[0]
    k = n if k is None else int(k)
    if not 0 < k <= n:
        raise ValueError(f"k must be in 1..{n}, got {k}")
    deadline = t0 + max_seconds if max_seconds else None
    oracle = _scalar_lmi_oracle(F0, k)

    def result(c, gh, status, steps, reason=None):
        lower = None if c is None else c - gh[0] / gh[1]
        return ScalarLMIResult(None if c is None else float(c), lower, status, steps,
                               time.perf_counter() - t0, reason)

    if k < n and not _chol_ok(-F0[:n - k, :n - k]):
        return result(None, None, "infeasible", 0, "the block that c does not multiply is not "
                      "negative definite in -F0, so F(c) is not positive definite for any c")
    c = max(1.0, float(np.linalg.norm(F0)))
    gh = oracle(c)
    for _ in range(max_doublings):
        if gh is not None:
            break
        c *= 2.0
        gh = oracle(c)
    if gh is None:
        return result(None, None, "infeasible", 0, f"F(c) not positive definite up to c = {c:.3g}")
    steps = 0
    while True:
        g, h = gh
        upper, safe = g / h, 1.0 / np.sqrt(h)      # safe <= c - c* <= upper
        if upper <= tol * max(abs(c), 1.0):
            return result(c, gh, "converged", steps)
        if steps >= max_steps:
            return result(c, gh, "max_steps", steps)
        if deadline is not None and time.perf_counter() > deadline:
            return result(c, gh, "time budget", steps)
        d = 0.99 * upper
        while True:
            steps += 1
            trial = oracle(c - d)
            if trial is not None or d <= safe:
                break
            d = max(np.sqrt(d * safe), 0.999 * safe)   # geometric bisection towards the Dikin step
        if trial is None:     # the Dikin step failed too: F(c) is at its rounding level
            return result(c, gh, "stalled", steps, "the step 1/sqrt(h), feasible in exact "
                          "arithmetic, failed its Cholesky: F(c) is at its rounding level")
        c, gh = c - d, trial


def _codesign_data(problem, design):
    """(G, Lt, s) of the co-design LMI in the scaled units of :func:`lmi.chi.codesign`: G's
    block-row j is G_j = (Abar - F_j C_j) E_j + E_j K, over s; Lt = (2 / s) L_1 (x) I."""
    N, m = problem.N, problem.m
    Acl = leader_error_dynamics(problem, design)
    Kc = design.K_coupling
    s = max(np.linalg.norm(Kc, 2), max(np.linalg.norm(A, 2) for A in Acl), 1.0)
    G = np.vstack([Kc[j * N:(j + 1) * N] for j in range(m)])
    for j in range(m):
        G[j * N:(j + 1) * N, j * N:(j + 1) * N] += Acl[j]
    return G / s, np.kron(design.L1, np.eye(N)) * (2.0 / s), s


def codesign_scaled_barrier(problem, design, *, tol=1e-7, mu=50.0, max_newton=400, margin=1e-7,
                            max_seconds=None):
    """The per-leader co-design restricted to T_j = s_j T_0, T_0 the paper's T: minimal chi
    with s_j T_0 >= I and

        sum_j s_j (E_j^T T_0 G_j + G_j^T T_0 E_j) - chi (2 L_1 (x) I) < 0,

    by the same barrier method as :func:`codesign_barrier`, in m + 1 variables. The
    restriction keeps the per-leader freedom of scaling each leader's Lyapunov block; its
    feasible points are feasible for the full per-leader co-design, so its chi bounds that
    optimum from above. It is what fits where the full Newton system (1 + m N (N + 1) / 2
    variables) does not. With C = blkdiag(T_0) G, R = C Y, Q = R C^T and Y = F^{-1}, the
    Hessian of -logdet F in the s_j is 2 tr(R_ji R_ij) + tr(Q_ij Y_ji) + tr(Y_ij Q_ji) (N x N
    blocks), so a Newton step costs one inverse and two products of order m N.

    Returns ``(chi, T_list, status, info)`` as :func:`codesign_barrier`; raises
    :class:`BarrierError` without a strictly feasible start.
    """
    with threadpool_limits(limits=1):
        return _scaled_barrier(problem, design, tol, mu, max_newton, margin, max_seconds)


def _scaled_barrier(problem, design, tol, mu, max_newton, margin, max_seconds):
    t_start = time.perf_counter()
    deadline = t_start + max_seconds if max_seconds else None
    N, m = problem.N, problem.m
    n = m * N
    G, Lt, scale = _codesign_data(problem, design)
    T0 = (design.T + design.T.T) / 2
    lam0 = float(np.linalg.eigvalsh(T0)[0])
    if not lam0 > 0:
        raise BarrierError("the paper's T is not positive definite")
    sig = 1.0 / lam0                                    # s_j T_0 >= I iff s_j >= sig
    C = np.vstack([T0 @ G[j * N:(j + 1) * N] for j in range(m)])
    L1 = design.L1 * (2.0 / scale)                      # Lt = L1 (x) I
    nu = n + m + 1                                      # barrier parameter

    def F_of(chi, sv):
        SC = np.repeat(sv, N)[:, None] * C
        return -(SC + SC.T) + chi * Lt - margin * np.eye(n)

    def phi(chi, sv, t):
        if chi <= 0 or np.any(sv <= sig):
            return np.inf
        L, info = _potrf(F_of(chi, sv), lower=1, clean=0, overwrite_a=1)
        if info != 0:
            return np.inf
        return (t * chi - 2 * float(np.sum(np.log(np.diag(L)))) - np.log(chi)
                - float(np.sum(np.log(sv - sig))))

    def system(chi, sv, t):
        Y = np.linalg.inv(F_of(chi, sv))
        Y = (Y + Y.T) / 2
        R = C @ Y
        Q = R @ C.T
        R4, Q4, Y4 = (X.reshape(m, N, m, N) for X in (R, Q, Y))
        # Y Lt and R Lt by the Kronecker structure of Lt = c (L_1 (x) I)
        YL = np.einsum("iakb,kj->iajb", Y4, L1).reshape(n, n)
        RL = np.einsum("iakb,kj->iajb", R4, L1).reshape(n, n)
        g = np.empty(m + 1)
        H = np.empty((m + 1, m + 1))
        g[0] = t - np.trace(YL) - 1.0 / chi
        H[0, 0] = np.sum(YL * YL.T) + 1.0 / chi ** 2
        d = sv - sig
        g[1:] = 2 * np.einsum("iaia->i", R4) - 1.0 / d
        T1 = np.einsum("jaib,ibja->ij", R4, R4)
        T2 = np.einsum("iajb,jbia->ij", Q4, Y4)
        H[1:, 1:] = 2 * T1 + T2 + T2.T + np.diag(1.0 / d ** 2)
        # d^2(-logdet F)/ds_i dchi = -tr(Y A_i Y Lt) = -2 tr((R Lt Y)_ii)
        H[1:, 0] = H[0, 1:] = -2 * np.einsum("iac,cia->i", RL.reshape(m, N, n),
                                             Y.reshape(n, m, N))
        return g, (H + H.T) / 2

    sv = np.full(m, 1.001 * sig)
    chi = 1.0
    while not np.isfinite(phi(chi, sv, 0.0)):
        chi *= 2.0
        if chi > 1e30:
            raise BarrierError("no strictly feasible start found for chi up to 1e30")
    chi *= 2.0
    chi_start = chi
    t = nu / chi
    newton, outer, status, dec, last = 0, 0, "max_newton", np.inf, 0.0
    while newton < max_newton:
        # centring at t by damped Newton; a step that would end past the deadline is not begun
        while newton < max_newton:
            t_step = time.perf_counter()
            if deadline is not None and t_step + last > deadline:
                break
            g, H = system(chi, sv, t)
            dx = _newton_step(H, g)
            dec = float(-g @ dx)
            newton += 1
            if dec / 2 <= 1e-9:
                break
            f0, step = phi(chi, sv, t), 1.0
            while step > 1e-12:
                f1 = phi(chi + step * dx[0], sv + step * dx[1:], t)
                if f1 <= f0 - 0.25 * step * dec:
                    break
                step *= 0.5
            if step <= 1e-12 or f0 - f1 <= 1e-15 * max(1.0, abs(f0)):
                break                                  # no progress at working precision
            chi, sv = chi + step * dx[0], sv + step * dx[1:]
            last = time.perf_counter() - t_step
        outer += 1
        if deadline is not None and time.perf_counter() + last > deadline:
            status = "time budget"
            break
        if nu / t <= tol * max(chi, 1e-6 * chi_start):
            status = "converged" if dec <= 0.25 else "stalled"
            break
        t *= mu
    info = {"newton_steps": newton, "outer_iterations": outer, "gap_bound": nu / t,
            "final_newton_decrement": float(dec), "seconds": time.perf_counter() - t_start,
            "scalings": [float(x) for x in sv], "restriction": "T_j = s_j T (the paper's T)"}
    return float(chi), [float(x) * T0 for x in sv], status, info
