"""Centralized closed loop under v = -R^{-1} Bbar^T P xbar (eq. 6, 19, 27; Lemma 3, Theorem 1)."""

from dataclasses import dataclass

import numpy as np

from .multifloat import mf_solve_refined, mf_to_float
from .pattern import pattern_amplitude
from .rounding import ZERO_RTOL
from .settings import DEFAULTS

__all__ = ["ClosedLoopAnalysis", "analyse_closed_loop", "left_null_vector"]


def left_null_vector(At, psi1):
    """psi_hat_1 with psi_hat_1^T At = 0 and psi_hat_1^T psi_1 = 1 (eq. 36).

    psi_hat_1 solves the bordered system

        [At^T   psi_1] [psi_hat_1]   [0]
        [psi_1^T  0  ] [    s    ] = [1],

    which is nonsingular exactly when the zero eigenvalue is simple (Lemma 3): then
    s = 0 and the first block row says psi_hat_1^T At = 0. The system is as ill-conditioned
    as the closed loop is non-normal, so it is solved with Rump's preconditioner and
    iterative refinement, the residual in double-double
    (:func:`ocp.multifloat.mf_solve_refined`). psi_hat_1 is then accurate to the rounding
    of its own entries for the floating-point At; a solve in double loses digits in
    proportion to the condition.

    Examples
    --------
    >>> import numpy as np
    >>> At = np.array([[-1.0, 1.0], [0.0, 0.0]])
    >>> y = left_null_vector(At, np.array([1.0, 1.0]))
    >>> bool(np.abs(y @ At).max() <= 1e-15 and abs(y @ np.ones(2) - 1) <= 1e-15)
    True
    """
    N = At.shape[0]
    K = np.zeros((N + 1, N + 1))
    K[:N, :N] = At.T
    K[:N, N] = psi1
    K[N, :N] = psi1
    rhs = np.zeros((N + 1, 1))
    rhs[N, 0] = 1.0
    sol, _ = mf_solve_refined(K, rhs, terms=2)
    return mf_to_float(sol)[:N, 0]


@dataclass
class ClosedLoopAnalysis:
    """Spectral facts of At = Abar - Bbar R^{-1} Bbar^T P (Lemma 3, Theorem 1).

    Attributes
    ----------
    A_closed : ndarray
    eigenvalues : ndarray (sorted by decreasing real part)
    zero_eigenvalue : complex
        The eigenvalue of smallest modulus.
    zero_eigenvalue_relative : float
        |zero_eigenvalue| / ||At||_2.
    n_nonnegative : int
        Eigenvalues with Re >= -1e-9 ||At|| (Lemma 3 says exactly 1).
    psi1, psi1_hat : ndarray
        Right and left zero eigenvectors, psi_hat^T psi = 1.
    right_residual, left_residual : float
        ||At psi1|| / (||At|| ||psi1||), same for psi_hat.
    slowest_rate : float
        -max Re over the non-zero eigenvalues (decay rate to the limit); <= 0 when the loop
        does not settle.
    p_predicted : float
        Pattern amplitude of x_inf = (psi_hat^T xbar0) x*, x* = alpha.
    xbar_limit : ndarray
    in_U1 : bool or None
        |psi_hat^T xbar0| > p0 sqrt(n)/||x*|| (None if p0 not given, or several zero modes).
    zero_modes : int
        Eigenvalues within ``ZERO_RTOL * ||At||`` of zero (Lemma 3: exactly 1 under
        Assumptions 1-3; a disconnected G can give one per component).
    semisimple : bool
        The zero eigenvalue has as many eigenvectors as its multiplicity, so the loop has a
        limit; with several zero modes it is the oblique projection of xbar0 onto the right
        kernel along the left one, and psi_hat (not unique) is None.
    limit_pattern_residual : float
        ||x_inf - p alpha|| / ||x_inf||: 0 when the limit is a point of the pattern.
    """

    A_closed: np.ndarray
    eigenvalues: np.ndarray
    zero_eigenvalue: complex
    zero_eigenvalue_relative: float
    n_nonnegative: int
    psi1: np.ndarray
    psi1_hat: np.ndarray
    right_residual: float
    left_residual: float
    slowest_rate: float
    p_predicted: float
    xbar_limit: np.ndarray
    in_U1: object
    zero_modes: int = 1
    semisimple: bool = True
    limit_pattern_residual: float = None


#: Largest condition number of W^T V (left and right kernel bases) for a semisimple zero.
SEMISIMPLE_COND = DEFAULTS.semisimple_cond


def _several_zero_modes(problem, At, w, k, nrm, xbar0):
    """The limit with k > 1 zero modes: the oblique projection V (W^T V)^-1 W^T xbar0."""
    U, _, Vt = np.linalg.svd(At)
    V, W = Vt[-k:].T, U[:, -k:]
    G = W.T @ V
    semisimple = bool(np.linalg.cond(G) <= SEMISIMPLE_COND)
    limit = V @ np.linalg.solve(G, W.T @ xbar0) if semisimple else np.full(At.shape[0], np.nan)
    rr = float(np.linalg.norm(At @ V) / nrm)
    lr = float(np.linalg.norm(W.T @ At) / nrm)
    return limit, semisimple, rr, lr


def analyse_closed_loop(problem, riccati, xbar0, p0=None):
    """Lemma 3 and Theorem 1 for a solved problem and an initial state xbar0.

    With one zero mode (Lemma 3) the limit is (psi_hat^T xbar0) psi_1; with several (G
    disconnected) it is the projection onto the zero eigenspace along the left one, which is
    reported with its distance from the pattern ray.
    """
    P = riccati.P
    At = problem.Abar - problem.Bbar @ np.linalg.solve(problem.R, problem.Bbar.T @ P)
    w = np.linalg.eigvals(At)
    w = w[np.argsort(-w.real)]
    nrm = np.linalg.norm(At, 2)
    iz = int(np.argmin(np.abs(w)))
    z = complex(w[iz])
    nonneg = int(np.sum(w.real >= -ZERO_RTOL * nrm))
    zero = np.abs(w) <= ZERO_RTOL * nrm
    k = max(int(zero.sum()), 1)
    if k > 1:
        rest = w[~zero]
        slowest = float(-rest.real.max()) if rest.size else np.inf
        limit, semisimple, rr, lr = _several_zero_modes(problem, At, w, k, nrm, xbar0)
        x = limit[:problem.n]
        p_pred = pattern_amplitude(x, problem.alpha) if semisimple else np.nan
        resid = (float(np.linalg.norm(x - p_pred * problem.alpha) / np.linalg.norm(x))
                 if semisimple and np.linalg.norm(x) > 0 else None)
        return ClosedLoopAnalysis(At, w, z, float(abs(z) / nrm), nonneg, problem.psi1, None, rr,
                                  lr, slowest, p_pred, limit, None, k, semisimple, resid)
    rest = np.delete(w, iz)
    slowest = float(-rest.real.max()) if rest.size else np.inf
    psi1 = problem.psi1
    psih = left_null_vector(At, psi1)
    rr = float(np.linalg.norm(At @ psi1) / (nrm * np.linalg.norm(psi1)))
    lr = float(np.linalg.norm(psih @ At) / (nrm * np.linalg.norm(psih)))
    coeff = float(psih @ xbar0)
    limit = coeff * psi1
    in_u1 = None
    if p0 is not None:
        in_u1 = bool(abs(coeff) > p0 * np.sqrt(problem.n) / np.linalg.norm(problem.x_star))
    p_pred = pattern_amplitude(limit[:problem.n], problem.alpha)
    x = limit[:problem.n]
    resid = (float(np.linalg.norm(x - p_pred * problem.alpha) / np.linalg.norm(x))
             if np.linalg.norm(x) > 0 else None)
    return ClosedLoopAnalysis(At, w, z, float(abs(z) / nrm), nonneg, psi1, psih, rr, lr,
                              slowest, p_pred, limit, in_u1, 1, True, resid)
