"""The chi ladder's exact numbers: the closed forms of the Schur LMI (= bound (16)) and of the
fixed-T LMI (14), and the consensus reduction they and the certificates share.

In the basis [U_c, U_r] of :func:`ocp.observer.consensus_basis`, L_1 (x) I = blkdiag(0, D),
D = diag(mu) (x) I, so a condition base - 2 c (L_1 (x) I) < 0 splits into B_cc < 0 on the
kernel and a generalised eigenvalue problem on its complement.
"""

import hashlib
from dataclasses import dataclass

import numpy as np

from ocp.linalg import symmetric_part as _sym
from ocp.observer import consensus_basis, leader_error_dynamics, lyapunov_phi

__all__ = ["closed_form_schur", "closed_form_fixed_T", "ConsensusReduction",
           "consensus_reduction", "codesign_base"]


def closed_form_schur(design):
    """Minimal chi of the Schur LMI = the bound (16): lambda_max(Phi + X^T X) / (2 lambda_2)."""
    X = design.Lambda_tilde + design.T_tilde @ design.K_coupling
    return float(np.linalg.eigvalsh(_sym(design.Phi + X.T @ X)).max() / (2 * design.lambda2))


@dataclass(frozen=True)
class ConsensusReduction:
    """``base`` in the consensus basis [U_c, U_r] of L_1 (x) I_N, its kernel eliminated.

    ``B_cc``, ``B_cr``: the blocks U_c^T base U_c, U_c^T base U_r; ``S`` the Schur
    complement B_rr - B_rc B_cc^{-1} B_cr; ``dh`` = (mu (x) 1_N)^{-1/2}, D = diag(mu) (x) I
    being U_r^T (L_1 (x) I) U_r; ``S_scaled`` = D^{-1/2} S D^{-1/2}. Then
    base - 2 c (L_1 (x) I) < 0 iff B_cc < 0 and 2 c I > S_scaled.
    """

    B_cc: np.ndarray
    B_cr: np.ndarray
    S: np.ndarray
    dh: np.ndarray
    S_scaled: np.ndarray


#: The last few reductions, by the bytes of (base, L_1, N): the ladder reduces the same Phi
#: for the fixed-T LMI, the closed form (twice) and each inflation of their certificates.
_REDUCTIONS = {}
_REDUCTIONS_KEPT = 2


def consensus_reduction(base, L1, N):
    """:class:`ConsensusReduction` of ``base`` for the coupling L_1 (x) I_N (its arrays are
    read-only: an equal ``base`` returns the same reduction)."""
    base, L1 = np.ascontiguousarray(base, dtype=float), np.ascontiguousarray(L1, dtype=float)
    key = (hashlib.blake2b(base.tobytes(), digest_size=16).digest(), base.shape,
           L1.tobytes(), L1.shape, int(N))
    if key not in _REDUCTIONS:
        if len(_REDUCTIONS) >= _REDUCTIONS_KEPT:
            _REDUCTIONS.pop(next(iter(_REDUCTIONS)))
        red = _consensus_reduction(base, L1, N)
        for a in (red.B_cc, red.B_cr, red.S, red.dh, red.S_scaled):
            a.flags.writeable = False
        _REDUCTIONS[key] = red
    return _REDUCTIONS[key]


def _consensus_reduction(base, L1, N):
    Uc, Ur, mu = consensus_basis(L1, N)
    Bcc, Bcr, Brr = Uc.T @ base @ Uc, Uc.T @ base @ Ur, Ur.T @ base @ Ur
    S = _sym(Brr - Bcr.T @ np.linalg.solve(Bcc, Bcr))
    dh = np.kron(mu, np.ones(N)) ** -0.5
    return ConsensusReduction(Bcc, Bcr, S, dh, _sym(dh[:, None] * S * dh[None, :]))


def closed_form_fixed_T(design, N):
    """Minimal chi with Phi - 2 chi (L_1 (x) I) < 0 for the paper's T (generalised eigenvalue).

    In the basis [U_c, U_r], L_1 (x) I = blkdiag(0, D), D = diag(mu) (x) I. The
    condition is Phi_cc < 0 and 2 chi D > S := Phi_rr - Phi_rc Phi_cc^{-1} Phi_cr,
    so chi* = lambda_max(D^{-1/2} S D^{-1/2}) / 2.

    Parameters
    ----------
    design : ObserverDesign
        The paper's observer (its Phi and L_1).
    N : int
        The order n + m of each leader's block.

    Returns
    -------
    chi : float
        chi*.
    top : float
        lambda_max(Phi_cc), negative where the consensus block is definite.
    """
    red = consensus_reduction(design.Phi, design.L1, N)
    top = float(np.linalg.eigvalsh(_sym(red.B_cc)).max())
    return float(np.linalg.eigvalsh(red.S_scaled).max() / 2), top



def codesign_base(problem, design, T_list):
    """The co-design LMI's matrix at chi = 0 for block-diagonal Lyapunov matrices T_j:
    Phi(T_1..T_m) of :func:`ocp.observer.lyapunov_phi` (the paper's Phi for T_j = T)."""
    return lyapunov_phi(leader_error_dynamics(problem, design), design.K_coupling, T_list)
