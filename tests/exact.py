"""Exact rational arithmetic on the floats a proof is given (python-flint's fmpq_mat): an
oracle independent of lmi.proofs, for the verdicts' soundness tests."""

import itertools

import numpy as np
from flint import fmpq, fmpq_mat


def rational(x):
    """The float x as the exact rational it is."""
    return fmpq(*float(x).as_integer_ratio())


def rational_matrix(parts):
    """The exact sum of a float array or of a tuple of them."""
    parts = parts if isinstance(parts, (tuple, list)) else (parts,)
    total = None
    for p in parts:
        p = np.atleast_2d(p)
        M = fmpq_mat([[rational(v) for v in row] for row in p])
        total = M if total is None else total + M
    return total


def _minor(M, idx):
    return fmpq_mat([[M[i, j] for j in idx] for i in idx]).det()


def positive_definite(M):
    """Exactly: every leading principal minor is positive (Sylvester's criterion)."""
    return all(_minor(M, range(k)) > 0 for k in range(1, M.nrows() + 1))


def positive_semidefinite(M):
    """Exactly: every principal minor is non-negative."""
    n = M.nrows()
    return all(_minor(M, idx) >= 0 for k in range(1, n + 1)
               for idx in itertools.combinations(range(n), k))


def lyapunov_holds(W, X, offset=None):
    """Whether X > 0 and W^T X + X W - offset < 0, exactly."""
    Wq, Xq = rational_matrix(W), rational_matrix(X)
    S = Wq.transpose() * Xq + Xq * Wq
    M = (rational_matrix(offset) if offset is not None else S * 0) - S
    return positive_definite(Xq) and positive_definite(M)


def inertia_holds(W, X):
    """Whether W^T X + X W < 0 and X is not positive semidefinite, exactly: then W has an
    eigenvalue in the open right half-plane (Ostrowski and Schneider)."""
    Wq, Xq = rational_matrix(W), rational_matrix(X)
    return positive_definite(-(Wq.transpose() * Xq + Xq * Wq)) and not positive_semidefinite(Xq)


def balls(A):
    """The float array A as an arb_mat (each float exactly)."""
    from flint import arb, arb_mat
    A = np.atleast_2d(A)
    return arb_mat([[arb(float(v)) for v in row] for row in A])


def ball_positive_definite(M):
    """Whether the symmetric arb_mat M is proven positive definite: a Cholesky in ball
    arithmetic whose every pivot is a ball of positive numbers (False: not proven)."""
    n = M.nrows()
    L = [[None] * n for _ in range(n)]
    for j in range(n):
        s = M[j, j] - sum((L[j][k] * L[j][k] for k in range(j)), 0)
        if not s > 0:
            return False
        L[j][j] = s.sqrt()
        for i in range(j + 1, n):
            L[i][j] = (M[i, j] - sum((L[i][k] * L[j][k] for k in range(j)), 0)) / L[j][j]
    return True


def design_w_balls(problem, design, T_list=None):
    """(W_0, M) of W(chi) = W_0 - chi M = blkdiag(Abar - F_j C_j) + K - chi blkdiag(T_j^-1)
    (L_1 (x) I), the design's floats in ball arithmetic: the exact matrices lie in every
    entry's ball."""
    from flint import arb, arb_mat
    m, N = problem.m, problem.N
    Ts = [design.T] * m if T_list is None else list(T_list)
    W0 = balls(design.K_coupling)
    A = balls(problem.Abar)
    for j, (F, C) in enumerate(zip(design.F_list, design.C_list)):
        D = A - balls(F) * balls(C)
        for a in range(N):
            for b in range(N):
                W0[j * N + a, j * N + b] += D[a, b]
    M = arb_mat(m * N, m * N)
    for j, T in enumerate(Ts):
        Ti = balls(T).inv()
        for k in range(m):
            lk = float(design.L1[j, k])
            if lk == 0.0:
                continue
            for a in range(N):
                for b in range(N):
                    M[j * N + a, k * N + b] = arb(lk) * Ti[a, b]
    return W0, M
