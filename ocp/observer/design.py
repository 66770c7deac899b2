"""The observer design of Sections 4-5: C_j (8), F from the filter ARE, T (11), Lambda_j, K, Phi
and the paper's bound (16).

Conventions. The control weight r enters through the gain K = R^{-1} Bbar^T P
(r = 1 is the paper), so every "Bbar_k Bbar_k^T P" of the paper reads
Bbar_k K_k with K_k the k-th row of K. Typos fixed per docs/paper-errata.md: eq. (13) uses
sum_k Bbar_k K_k (e_k - e_j); (14) uses L_1 (x) I_{n+m}; (15)-(17) use
T~ K; W = I_{n+m}.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from ..errors import InputError, NotObservableError, NumericalFailure, reraise_input_error
from ..linalg import spectral_abscissa, unobservable_subspace
from ..riccati import newton_kleinman

__all__ = ["ObserverDesignError", "ObserverDesign", "measurement_matrices", "coupling_matrix",
           "design_observer", "paper_chi_bound", "lyapunov_phi"]


class ObserverDesignError(NumericalFailure):
    """A numerical step of the observer recipe of Sections 4-5 failed (named in the message)."""


def measurement_matrices(problem):
    """C_j (eq. 8), 2 x (n+m): leader i_j sees x_{i_j} and z_j. Returns (list C_j, stacked C)."""
    n, m = problem.n, problem.m
    Cs = []
    for j, i in enumerate(problem.leaders):
        C = np.zeros((2, n + m))
        C[0, i] = 1.0
        C[1, n + j] = 1.0
        Cs.append(C)
    return Cs, np.vstack(Cs)


@dataclass
class ObserverDesign:
    """Every named quantity of the Section 4 / Section 5 observer design.

    Attributes
    ----------
    C_list, C : measurement matrices (eq. 8).
    P_hat : filter ARE solution m Abar P + m P Abar^T - P C^T C P + I = 0 (Section 5).
    F, F_list : F = P_hat C^T, F_j = P_hat C_j^T (eq. 46).
    T : Lyapunov solution of (m Abar - F C)^T T + T (m Abar - F C) = -I (eq. 11).
    N_list : N_j = Abar - Bbar K - F_j C_j (eq. 41).
    Lambda_list : Lambda_j = (Abar - F_j C_j)^T T + T (Abar - F_j C_j).
    K_coupling : K = I_m (x) (-Bbar K) + 1_m (x) [Bbar_1 K_1, ..., Bbar_m K_m] (under eq. 16).
    K_hat : [Bbar_1 K_1, ..., Bbar_m K_m] (eq. 40).
    T_bar, T_tilde, Lambda_block, Lambda_tilde, Phi : as under (16) and in (15).
    L1, lambda2 : leader-graph Laplacian and its lambda_2.
    checks : dict of residuals of every solve and identity, each relative.
    """

    C_list: list
    C: np.ndarray
    P_hat: np.ndarray
    F: np.ndarray
    F_list: list
    T: np.ndarray
    N_list: list
    Lambda_list: list
    K_coupling: np.ndarray
    K_hat: np.ndarray
    T_bar: np.ndarray
    T_tilde: np.ndarray
    Lambda_block: np.ndarray
    Lambda_tilde: np.ndarray
    Phi: np.ndarray
    L1: np.ndarray
    lambda2: float
    gain: np.ndarray
    observable: bool
    checks: dict = field(default_factory=dict)


def coupling_matrix(problem, gain):
    """(K_coupling, K_hat) of eq. (16) and (40) for the feedback gain K = R^{-1} Bbar^T P."""
    m = problem.m
    Bb = problem.Bbar
    blocks = [Bb[:, [k]] @ gain[[k], :] for k in range(m)]   # Bbar_k K_k
    K_hat = np.hstack(blocks)
    BK = Bb @ gain
    Kc = np.kron(np.ones((m, 1)), K_hat) - np.kron(np.eye(m), BK)
    return Kc, K_hat


def lyapunov_phi(A_list, K_coupling, T_list):
    """Phi(T_1..T_m) = T_bar K + K^T T_bar + blkdiag(A_j^T T_j + T_j A_j), T_bar = blkdiag(T_j):
    the matrix of V' = e^T Phi e for V = sum_j e_j^T T_j e_j along the uncoupled error dynamics
    (eq. 14 at chi = 0, with A_j = Abar - F_j C_j). With T_j = T it is Phi of (15)."""
    Tb = sla.block_diag(*T_list)
    Lam = sla.block_diag(*[A.T @ T + T @ A for A, T in zip(A_list, T_list)])
    return Tb @ K_coupling + K_coupling.T @ Tb + Lam


def _filter_gain(problem, C, checks):
    """P_hat of the filter ARE m Abar P + m P Abar^T - P C^T C P + I = 0 (Section 5), refined
    by Newton-Kleinman, with its residual and smallest eigenvalue in ``checks``."""
    m, N, Ab = problem.m, problem.N, problem.Abar
    # the filter ARE in CARE form: a = (m Abar)^T, b = C^T
    try:
        Ph = sla.solve_continuous_are((m * Ab).T, C.T, np.eye(N), np.eye(C.shape[0]))
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        raise ObserverDesignError(f"filter ARE failed: {exc}") from None
    Ph = (Ph + Ph.T) / 2
    Ph, _ = newton_kleinman((m * Ab).T, C.T, np.eye(N), np.eye(C.shape[0]), Ph)
    res = m * Ab @ Ph + m * Ph @ Ab.T - Ph @ C.T @ C @ Ph + np.eye(N)
    checks["filter_are_relative_residual"] = float(np.linalg.norm(res) / np.linalg.norm(Ph))
    checks["filter_are_min_eig"] = float(np.linalg.eigvalsh(Ph).min())
    return Ph


def _lyapunov_T(Ao, checks):
    """T of (11), (m Abar - F C)^T T + T (m Abar - F C) = -I, with its checks."""
    N = Ao.shape[0]
    checks["m_Abar_minus_FC_abscissa"] = spectral_abscissa(Ao)
    if checks["m_Abar_minus_FC_abscissa"] >= 0:
        raise ObserverDesignError("m Abar - F C is not Hurwitz")
    T = sla.solve_continuous_lyapunov(Ao.T, -np.eye(N))
    T = (T + T.T) / 2
    checks["lyapunov_T_relative_residual"] = float(
        np.linalg.norm(Ao.T @ T + T @ Ao + np.eye(N)) / np.linalg.norm(T))
    checks["T_min_eig"] = float(np.linalg.eigvalsh(T).min())
    if checks["T_min_eig"] <= 0:
        raise ObserverDesignError("T from eq. (11) is not positive definite")
    return T


def design_observer(problem, P):
    """The observer of Section 5: F from the filter ARE, T from (11), Lambda_j, K, Phi.

    Raises
    ------
    NotObservableError
        (Abar, C) is not observable from the leaders' measurements (an input property).
    ObserverDesignError
        The filter ARE fails, m Abar - F C is not Hurwitz, or T is not positive definite.
    """
    m, N = problem.m, problem.N
    Ab = problem.Abar
    gain = np.linalg.solve(problem.R, problem.Bbar.T @ P)
    Cs, C = measurement_matrices(problem)
    unobs = unobservable_subspace(Ab, C)
    if unobs.shape[1]:
        raise NotObservableError(
            f"(Abar, C) is not observable (unobservable dimension {unobs.shape[1]}): "
            "the leaders' own measurements cannot reconstruct the state")
    checks = {}
    Ph = _filter_gain(problem, C, checks)
    F = Ph @ C.T
    Fs = [Ph @ Cj.T for Cj in Cs]
    T = _lyapunov_T(m * Ab - F @ C, checks)
    BK = problem.Bbar @ gain
    Acl = [Ab - Fj @ Cj for Fj, Cj in zip(Fs, Cs)]
    Lams = [A.T @ T + T @ A for A in Acl]
    checks["sum_Lambda_plus_I"] = float(np.linalg.norm(sum(Lams) + np.eye(N)) / np.linalg.norm(T))
    Kc, K_hat = coupling_matrix(problem, gain)
    omega = np.random.default_rng(0).normal(size=N)
    # K = 0 when m = 1 (nothing to couple): the identity then holds trivially
    checks["K_consensus_annihilation"] = float(
        np.linalg.norm(Kc @ np.kron(np.ones(m), omega))
        / max(np.linalg.norm(Kc) * np.linalg.norm(omega), np.finfo(float).tiny))
    Phi = lyapunov_phi(Acl, Kc, [T] * m)
    return ObserverDesign(
        C_list=Cs, C=C, P_hat=Ph, F=F, F_list=Fs, T=T,
        N_list=[Ab - BK - Fj @ Cj for Fj, Cj in zip(Fs, Cs)],
        Lambda_list=Lams, K_coupling=Kc, K_hat=K_hat, T_bar=np.kron(np.eye(m), T),
        T_tilde=np.kron(np.ones((1, m)), T), Lambda_block=sla.block_diag(*Lams),
        Lambda_tilde=np.hstack(Lams), Phi=(Phi + Phi.T) / 2, L1=problem.L1,
        lambda2=problem.lambda2, gain=gain, observable=True, checks=checks)


def paper_chi_bound(design):
    """The paper's bound (16), corrected per docs/paper-errata.md, item 4:

    chi > lambda_max( Phi + (Lambda~ + T~ K)^T W^{-1} (Lambda~ + T~ K) ) / (2 lambda_2(L_1)),
    W = I.

    Parameters
    ----------
    design : ObserverDesign
        From :func:`ocp.observer.design_observer`.

    Returns
    -------
    float
        The right-hand side.

    Raises
    ------
    InputError
        A single leader (lambda_2(L_1) = 0): the bound is undefined.
    """
    if design.lambda2 <= 0:
        raise InputError(
            "bound (16) needs lambda_2(L_1) > 0; with a single leader L_1 = 0 and chi multiplies "
            "nothing (W does not depend on chi)")
    X = design.Lambda_tilde + design.T_tilde @ design.K_coupling
    S = design.Phi + X.T @ X
    return float(np.linalg.eigvalsh((S + S.T) / 2).max() / (2 * design.lambda2))

