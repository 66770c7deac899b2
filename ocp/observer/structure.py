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

__all__ = ["ErrorMatrixStructure", "ShiftedSolver"]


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
        eye = np.eye(s.N)
        self._lu = [_lu(s.A_bk - chi * mu * s.T_inv - sigma * eye) for mu in s.mu]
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
        vec = X.ndim == 1
        Xb = X.reshape(s.m, s.N, -1)
        # (V (x) I)^T x: block k is sum_j V[j, k] x_j
        Z = np.einsum("jk,jnc->knc", s.V, Xb)
        for k, lu in enumerate(self._lu):
            Z[k] = sla.lu_solve(lu, Z[k], trans=trans, check_finite=False)
        out = np.einsum("jk,knc->jnc", s.V, Z).reshape(X.shape[0], -1)
        return out[:, 0] if vec else out

    def solve(self, x):
        """S^{-1} x."""
        u = self._d_solve(x, 0)
        return u - self._Y @ sla.lu_solve(self._cap, self.s.Qt @ u, check_finite=False)

    def solve_transpose(self, x):
        """S^{-T} x."""
        u = self._d_solve(x, 1)
        return u - self._Yt @ sla.lu_solve(self._cap_t, self.s.P.T @ u, check_finite=False)


def _lu(A):
    lu = sla.lu_factor(A, check_finite=False)
    if not np.all(np.isfinite(lu[0])) or np.any(np.diag(lu[0]) == 0):
        raise np.linalg.LinAlgError("singular to working precision")
    return lu
