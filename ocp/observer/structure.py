"""W^(chi) of eq. (26) as a Kronecker part that the leaders' consensus basis block-diagonalises,
plus a part of low rank: solves with W^(chi) - sigma I at the cost of m problems of order N.

With the paper's design (T_j = T for every leader), eq. (26) reads

    W^(chi) = I_m (x) (Abar - Bbar K) - chi L_1 (x) T^{-1} + E,
    E = blkdiag(-F_j C_j) + 1_m (x) [Bbar_1 K_1, ..., Bbar_m K_m]
      = blkdiag(F_j) blkdiag(-C_j) + (1_m (x) Bbar) blkdiag(K_1, ..., K_m),

K_j the j-th row of the feedback gain. With V^T L_1 V = diag(0, mu_2, ..., mu_m), V orthogonal
(:func:`~ocp.observer.error_dynamics.leader_consensus_basis`), the Kronecker part is
(V (x) I) blkdiag(G_k) (V (x) I)^T with G_k = Abar - Bbar K - chi mu_k T^{-1}, and E has rank
r = sum_j rank(C_j) + m. The Sherman-Morrison-Woodbury formula then solves with
W^(chi) - sigma I through m LU factorisations of order N and one of order r, where the dense
LU costs (mN)^3.

The formula is exact in exact arithmetic; in floating point its error grows with the
condition of its r x r capacitance matrix. The solves here only shape a transform whose Ritz
pairs are checked against W^(chi) itself (:func:`ocp.linalg.cayley_eigenpairs` computes the
residuals from the dense matrix), so an inaccurate solve costs a reading, never a wrong one.
"""

import numpy as np
import scipy.linalg as sla

from .error_dynamics import leader_consensus_basis

__all__ = ["ErrorMatrixStructure", "ShiftedSolver", "ConsensusBlocks"]


class ErrorMatrixStructure:
    """The Kronecker and low-rank parts of W^(chi) (eq. 26) for the paper's design.

    Parameters
    ----------
    problem, design : the pattern problem and its observer design (T_j = T for every leader).
    """

    def __init__(self, problem, design):
        m, N = problem.m, problem.N
        self.m, self.N = m, N
        self.V, mu = leader_consensus_basis(design.L1)
        self.mu = np.concatenate([[0.0], mu])
        self.A_bk = problem.Abar - problem.Bbar @ design.gain
        self.T_inv = np.linalg.inv(design.T)
        F = sla.block_diag(*design.F_list)
        C = sla.block_diag(*design.C_list)
        gain_rows = sla.block_diag(*[design.gain[[k], :] for k in range(m)])
        # E = P Q^T
        self.P = np.hstack([F, np.kron(np.ones((m, 1)), problem.Bbar)])
        self.Qt = np.vstack([-C, gain_rows])

    @property
    def rank(self):
        """r, the number of columns of the low-rank part's factors."""
        return self.P.shape[1]

    def shifted(self, chi, sigma):
        """The :class:`ShiftedSolver` of W^(chi) - sigma I."""
        return ShiftedSolver(self, chi, sigma)

    def consensus(self, chi):
        """The :class:`ConsensusBlocks` of W^(chi)."""
        return ConsensusBlocks(self, chi)

    def blocks(self, chi, sigma=0.0):
        """(G_k - sigma I for k = 0..m-1), the Kronecker part's diagonal blocks, (m, N, N)."""
        eye = np.eye(self.N)
        return np.stack([self.A_bk - chi * mu * self.T_inv - sigma * eye for mu in self.mu])


def _to_basis(V, X, m, N):
    """(V (x) I_N)^T X for X of shape (mN, k): block k is sum_j V[j, k] X_j."""
    return np.einsum("jk,jnc->knc", V, X.reshape(m, N, -1)).reshape(m * N, -1)


def _from_basis(V, X, m, N):
    """(V (x) I_N) X."""
    return np.einsum("jk,knc->jnc", V, X.reshape(m, N, -1)).reshape(m * N, -1)


class ConsensusBlocks:
    """W^(chi) in the consensus coordinates of :mod:`ocp.observer.slow_fast`,

        (V (x) I)^T W^(chi) (V (x) I) = blkdiag(G_0, ..., G_{m-1}) + P^ Q^^T,

    P^ = (V (x) I)^T P and Q^ = (V (x) I)^T Q. Its blocks (the first N coordinates are the
    consensus c, the rest the disagreement r): A_cc = G_0 + P^_c Q^_c^T, A_cr = P^_c Q^_r^T,
    A_rc = P^_r Q^_c^T and A_rr = blkdiag(G_1..G_{m-1}) + P^_r Q^_r^T. The coupling blocks
    have rank r; A_rr is solved with by the Woodbury formula and multiplied block by block.

    Raises
    ------
    numpy.linalg.LinAlgError
        A block G_k (k >= 1) or the capacitance matrix is singular to working precision.
    """

    def __init__(self, structure, chi):
        s = structure
        m, N = s.m, s.N
        self.m, self.N = m, N
        self.G = s.blocks(chi)
        Ph, Qh = _to_basis(s.V, s.P, m, N), _to_basis(s.V, s.Qt.T, m, N)
        self.Pc, self.Pr, self.Qc, self.Qr = Ph[:N], Ph[N:], Qh[:N], Qh[N:]
        self._lu = [_lu(G) for G in self.G[1:]]
        self._Y = self._rr_block_solve(self.Pr)
        self._cap = _lu(np.eye(s.rank) + self.Qr.T @ self._Y)

    def _rr_block_solve(self, X):
        return _block_solve(self._lu, X.reshape(self.m - 1, self.N, -1).copy()).reshape(X.shape)

    def acc(self):
        return self.G[0] + self.Pc @ self.Qc.T

    def arc(self):
        return self.Pr @ self.Qc.T

    def acr(self):
        """A_cr, dense (N x (m-1) N)."""
        return self.Pc @ self.Qr.T

    def acr_times(self, X):
        return self.Pc @ (self.Qr.T @ X)

    def arr_times(self, X):
        Z = np.matmul(self.G[1:], X.reshape(self.m - 1, self.N, -1))
        return Z.reshape(X.shape) + self.Pr @ (self.Qr.T @ X)

    def arr_solve(self, X):
        """A_rr^{-1} X."""
        u = self._rr_block_solve(X)
        return _woodbury(u, self._Y, self._cap, self.Qr.T)

    def arr(self):
        """A_rr, dense."""
        N, k = self.N, self.m - 1
        out = self.Pr @ self.Qr.T
        for j in range(k):
            out[j * N:(j + 1) * N, j * N:(j + 1) * N] += self.G[j + 1]
        return out


class ShiftedSolver:
    """Solves with S = W^(chi) - sigma I and with S^T, by the Sherman-Morrison-Woodbury
    formula on :class:`ErrorMatrixStructure`: S = D + P Q^T, D = (V (x) I) blkdiag(G_k -
    sigma I) (V (x) I)^T.

    Raises
    ------
    numpy.linalg.LinAlgError
        A block G_k - sigma I or the capacitance matrix is singular to working precision.
    """

    def __init__(self, structure, chi, sigma):
        s = structure
        self.s = s
        self._lu = [_lu(G) for G in s.blocks(chi, sigma)]
        # D^{-1} P and D^{-T} Q, then the capacitance matrices I + Q^T D^{-1} P and its
        # transpose's
        self._Y = self._d_solve(s.P, 0)
        self._Yt = self._d_solve(s.Qt.T, 1)
        r = s.rank
        self._cap = _lu(np.eye(r) + s.Qt @ self._Y)
        self._cap_t = _lu(np.eye(r) + s.P.T @ self._Yt)

    def _d_solve(self, X, trans):
        """D^{-1} X (``trans`` 0) or D^{-T} X (1), X of shape (mN,) or (mN, k)."""
        s = self.s
        Z = _block_solve(self._lu, _to_basis(s.V, X, s.m, s.N).reshape(s.m, s.N, -1), trans)
        out = _from_basis(s.V, Z, s.m, s.N)
        return out[:, 0] if X.ndim == 1 else out

    def solve(self, x):
        """S^{-1} x."""
        u = self._d_solve(x, 0)
        return _woodbury(u, self._Y, self._cap, self.s.Qt)

    def solve_transpose(self, x):
        """S^{-T} x."""
        u = self._d_solve(x, 1)
        return _woodbury(u, self._Yt, self._cap_t, self.s.P.T)


def _block_solve(lus, Z, trans=0):
    """Z[k] <- G_k^{-1} Z[k] (``trans`` 1: G_k^{-T} Z[k]) for the LU factors ``lus`` of the
    blocks, in place; Z of shape (blocks, N, columns)."""
    for k, lu in enumerate(lus):
        Z[k] = sla.lu_solve(lu, Z[k], trans=trans, check_finite=False)
    return Z


def _woodbury(u, Y, cap, Zt):
    """u - Y (I + Z^T Y)^{-1} Z^T u, with u = D^{-1} x and Y = D^{-1} U already solved and
    ``cap`` the LU of I + Z^T Y: (D + U Z^T)^{-1} x by the Sherman-Morrison-Woodbury
    formula."""
    return u - Y @ sla.lu_solve(cap, Zt @ u, check_finite=False)


def _lu(A):
    lu = sla.lu_factor(A, check_finite=False)
    if not np.all(np.isfinite(lu[0])) or np.any(np.diag(lu[0]) == 0):
        raise np.linalg.LinAlgError("singular to working precision")
    return lu
