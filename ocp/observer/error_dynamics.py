"""The estimation-error dynamics (13), (26) and the closed loops (40) built from a design.

With per-leader Lyapunov matrices T_j (``T_list``) leader j couples with
chi T_j^{-1} in eq. (10); the paper's design is T_j = T for all j. Every function here
takes ``T_list=None`` for the paper's design.
"""

import numpy as np
import scipy.linalg as sla

__all__ = ["error_matrix", "coupling_direction", "leader_error_dynamics", "observer_drift",
           "consensus_basis", "weighted_error_pencil", "pencil_factors", "full_closed_loop",
           "distributed_loop_matrix", "local_rules_similarity_residual", "effective_gain"]


def effective_gain(chi, T_list):
    """chi max_j lambda_max(T_j^{-1}) = chi / min_j lambda_min(T_j): the largest gain with which
    an observer of (10) weighs its neighbours' differences (T_j positive definite).

    Parameters
    ----------
    chi : float
        The coupling gain.
    T_list : list of ndarray
        The leaders' T_j.

    Returns
    -------
    float
        The effective gain.

    Examples
    --------
    >>> import numpy as np
    >>> effective_gain(2.0, [np.diag([4.0, 0.5]), np.eye(2)])
    4.0
    """
    return float(chi / min(np.linalg.eigvalsh(T).min() for T in T_list))


def error_matrix(problem, design, chi, T_list=None):
    """W^(chi) of eq. (26): blkdiag(Abar - F_j C_j) + K - chi blkdiag(T_j^{-1}) (L_1 (x) I)."""
    Cpl = coupling_direction(problem, design, T_list)
    return observer_drift(problem, design) + design.K_coupling - chi * Cpl


def coupling_direction(problem, design, T_list=None):
    """M = blkdiag(T_j^{-1}) (L_1 (x) I), so that W^(chi) = W^(0) - chi M (eq. 26)."""
    m, N = problem.m, problem.N
    Tinv = ([np.linalg.inv(design.T)] * m if T_list is None
            else [np.linalg.inv(Tj) for Tj in T_list])
    # block (j, k) is L_1[j, k] T_j^{-1}: the product of the block-diagonal factor with
    # L_1 (x) I has one non-zero term per entry, so this is the same floats without the
    # (mN)^3 product
    M = np.empty((m * N, m * N))
    for j in range(m):
        M[j * N:(j + 1) * N] = np.kron(design.L1[j], Tinv[j])
    return M


def leader_error_dynamics(problem, design):
    """[Abar - F_1 C_1, ..., Abar - F_m C_m], each leader's uncoupled error dynamics (eq. 26)."""
    return [problem.Abar - Fj @ Cj for Fj, Cj in zip(design.F_list, design.C_list)]


def observer_drift(problem, design):
    """blkdiag(Abar - F_j C_j), the uncoupled part of eq. (26)."""
    return sla.block_diag(*leader_error_dynamics(problem, design))


def leader_consensus_basis(L1):
    """(V, mu): orthonormal V = [1/sqrt(m) 1_m, V_r] (m x m) with V_r^T L1 V_r = diag(mu),
    mu the Laplacian's non-zero eigenvalues, sorted (length m - 1)."""
    w, V = np.linalg.eigh(L1)
    m = L1.shape[0]
    # the eigenvector of 0 is +-1/sqrt(m); force it exactly
    Vr = V[:, 1:]
    Vr = Vr - np.outer(np.ones(m) / m, np.ones(m) @ Vr)
    Vr, _ = np.linalg.qr(Vr)
    mu = np.diag(Vr.T @ L1 @ Vr)
    return np.hstack([np.ones((m, 1)) / np.sqrt(m), Vr]), mu


def consensus_basis(L1, N):
    """Orthonormal U = [U_c, U_r] with U_c = (1/sqrt m) 1_m (x) I_N and U_r spanning its complement.

    U_r^T (L1 (x) I) U_r = diag(mu_2..mu_m) (x) I_N with mu the Laplacian's non-zero eigenvalues.
    Returns (U_c, U_r, mu) — mu sorted, of length m - 1.
    """
    V, mu = leader_consensus_basis(L1)
    Uc = np.kron(V[:, :1], np.eye(N))
    Ur = np.kron(V[:, 1:], np.eye(N))
    return Uc, Ur, mu


def weighted_error_pencil(problem, design, chi, T_list=None):
    """(G, T_bar) with T_bar W^(chi) = G = T_bar (blkdiag(Abar - F_j C_j) + K) - chi (L_1 (x) I).

    The same error dynamics (26) written as T_bar e' = G e. Here the coupling
    enters as the exact Laplacian chi (L_1 (x) I), so its kernel 1_m (x) R^{n+m}
    survives rounding and no T^{-1} multiplies chi: where T is ill-conditioned, the
    componentwise condition number of Theorem 3's limit computed from G is smaller than from
    W^ by orders of magnitude (docs/methods.md). T_bar = blkdiag(T_j).
    """
    Tb, DK = pencil_factors(problem, design, T_list)
    return Tb @ DK - chi * np.kron(design.L1, np.eye(problem.N)), Tb


def pencil_factors(problem, design, T_list=None):
    """(T_bar, blkdiag(Abar - F_j C_j) + K): G = T_bar (D + K) - chi (L_1 (x) I)."""
    Ts = [design.T] * problem.m if T_list is None else list(T_list)
    return sla.block_diag(*Ts), observer_drift(problem, design) + design.K_coupling


def full_closed_loop(problem, design, chi, T_list=None):
    """M^ = [[A~, -K^], [0, W^]] of eq. (40) in (xbar, e) coordinates."""
    At = problem.Abar - problem.Bbar @ design.gain
    W = error_matrix(problem, design, chi, T_list)
    N, mN = problem.N, W.shape[0]
    M = np.zeros((N + mN, N + mN))
    M[:N, :N] = At
    M[:N, N:] = -design.K_hat
    M[N:, N:] = W
    return M


def distributed_loop_matrix(problem, design, chi, T_list=None):
    """The plant and the m observers (10) in (xbar, xhat_1, ..., xhat_m) coordinates.

    Built from the local rules only: leader j applies v_j = -K_j xhat_j (eq. 9),
    its observer uses N_j, F_j o_j = F_j C_j xbar and chi T_j^{-1} times the
    differences to its leader-graph neighbours. Independent of eq. (26)/(40).
    """
    m, N = problem.m, problem.N
    Tinv = [np.linalg.inv(design.T)] * m if T_list is None else [np.linalg.inv(T) for T in T_list]
    S = np.zeros((N * (m + 1), N * (m + 1)))
    S[:N, :N] = problem.Abar
    for k in range(m):
        S[:N, N * (k + 1):N * (k + 2)] -= problem.Bbar[:, [k]] @ design.gain[[k], :]
    A1 = design.L1
    for j in range(m):
        rj = slice(N * (j + 1), N * (j + 2))
        S[rj, :N] = design.F_list[j] @ design.C_list[j]
        S[rj, rj] = design.N_list[j]
        for k in np.flatnonzero(A1[j] < 0):   # neighbours in G_l
            rk = slice(N * (k + 1), N * (k + 2))
            S[rj, rk] += chi * Tinv[j]
            S[rj, rj] -= chi * Tinv[j]
    return S


def local_rules_similarity_residual(problem, design, chi, T_list=None):
    """|| V^{-1} S V - M^ || / ||M^|| for V: (xbar, e) -> (xbar, xhat_j = xbar + e_j).

    S is :func:`distributed_loop_matrix` (built from the local rules (9)-(10)),
    M^ is :func:`full_closed_loop` (eq. 26, 40): a small value confirms that
    the error dynamics (13) follow from the observer as implemented.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
    chi : float
        The coupling gain.
    T_list : list of ndarray, optional
        The leaders' T_j (default: the paper's T for every leader).

    Returns
    -------
    float
        The relative residual.
    """
    m, N = problem.m, problem.N
    S = distributed_loop_matrix(problem, design, chi, T_list)
    M = full_closed_loop(problem, design, chi, T_list)
    V = np.eye(N * (m + 1))
    V[N:, :N] = np.kron(np.ones((m, 1)), np.eye(N))
    Vinv = V.copy()
    Vinv[N:, :N] *= -1
    return float(np.linalg.norm(Vinv @ S @ V - M) / np.linalg.norm(M))

