"""The slow-fast split of the error dynamics W^(chi) (eq. 26) in the consensus basis.

In the orthonormal consensus basis V (x) I_N, V = [1/sqrt(m), V_r] (:func:`consensus_basis`),
the coupling M = blkdiag(T_j^{-1}) (L_1 (x) I) of W^(chi) = W_0 - chi M vanishes on the
consensus block column (L_1 1 = 0), so

    A(chi) = [[A_cc, A_cr(chi)], [A_rc, A_rr(chi)]]

with A_rc independent of chi and A_rr(chi) ~ -chi diag(mu) (x) T^{-1} strongly stable: the
disagreement directions are fast, the consensus direction slow. The fast manifold r = H c is
invariant when H solves the non-symmetric Riccati equation

    A_rc + A_rr H - H A_cc - H A_cr H = 0,

and then G = [[I, 0], [-H, I]] (whose inverse [[I, 0], [H, I]] is exact for any float H)
makes G A G^{-1} = [[A_s, A_cr], [0, A_f]] block triangular, with the slow subsystem
A_s = A_cc + A_cr H (order N) and the fast one A_f = A_rr - H A_cr. The eigenvalues of
W^(chi) are those of A_s and of A_f (Kokotovic, Khalil & O'Reilly, Singular Perturbation
Methods in Control, SIAM 1999, Sec. 2.2, the Chang transformation). Near the stability
threshold only A_s has an eigenvalue near the imaginary axis; its abscissa, of an N x N matrix
whose norm is that of W_0 rather than chi ||M||, crosses zero where the spectral abscissa of
W^(chi) does, but with a rounding level orders of magnitude smaller.

The split also gives a Lyapunov matrix of W^(chi) that reaches the threshold: in the
coordinates (c, r - H c) the block-triangular system has

    X~ = [[X_s, X_sf], [X_sf^T, beta I (x) Z]],   A_s^T X_s + X_s A_s = -I,
    A_s^T X_sf + X_sf A_f + X_s A_cr = 0,

so that -(X~ A~ + A~^T X~) = blkdiag(I, beta Q_Z - (A_cr^T X_sf + X_sf^T A_cr)) with
Q_Z = -(I (x) Z) A_f - A_f^T (I (x) Z) > 0, positive definite once beta lambda_min(Q_Z)
exceeds the norm of the correction (:func:`split_lyapunov`). Where A_s has an
eigenvalue in the right half-plane the same X_s is indefinite and X proves instability
(Ostrowski-Schneider). X_s alone is the slow subsystem's: its norm grows like the inverse of
the distance to the threshold, but no coupling has to be dominated by shrinking it.

H is found by the fixed point H <- H - A_rr^{-1} (residual), one LU factorisation of
A_rr(chi) per chi; it contracts while the fast subsystem is much faster than the slow one,
which is what a chi near the threshold makes it. A split is only a construction: proofs
about W^(chi) do not rest on it (:mod:`lmi.chains.bracket`).
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ..errors import InputError, NumericalFailure
from ..linalg import norm_2
from ..rounding import rounding_level
from .error_dynamics import consensus_basis, coupling_direction, error_matrix

__all__ = ["SlowFastSplit", "SlowFastSystem", "consensus_blocks", "fast_manifold",
           "structured_fast_manifold", "refine_fast_manifold", "split_lyapunov",
           "coupling_sylvester", "dominating_weight"]

#: The fixed point stops once its relative residual is below this (a few units of rounding).
RESIDUAL_TOL = 64 * np.finfo(float).eps
#: ... or after this many steps (then it is reported as not converged).
MAX_STEPS = 400
#: Steps without a tenth's progress after which a fixed point run to its floor stops there.
FLOOR_STALL_STEPS = 3
#: A fixed point stops once its residual has not fallen by a tenth in this many steps (it is
#: then at its rounding level, or contracts too slowly to be of use).
STALL_STEPS = 10


def consensus_blocks(W, V, N):
    """(V (x) I_N)^T W (V (x) I_N) block by block (m^3 N^2 operations, not (mN)^3)."""
    m = V.shape[0]
    Wb = np.tensordot(W.reshape(m, N, m, N), V, axes=([2], [0]))       # (j, p, q, b)
    Wb = np.tensordot(V, Wb, axes=([0], [0]))                          # (a, p, q, b)
    return Wb.transpose(0, 1, 3, 2).reshape(m * N, m * N)


@dataclass(frozen=True)
class SlowFastSplit:
    """The split of W^(chi) at one chi (see the module).

    Attributes
    ----------
    chi : float or None
    H : ndarray, ((m-1) N, N)
        The fast manifold r = H c.
    slow, fast : ndarray
        A_s = A_cc + A_cr H and A_f = A_rr - H A_cr.
    coupling : ndarray, (N, (m-1) N)
        A_cr(chi), the block above the diagonal of the triangular form.
    residual : float
        ||A_rc + A_rr H - H A_cc - H A_cr H||_F relative to ||A_rr||_F ||H||_F + ||A_rc||_F.
    residual_norm : float
        That Frobenius norm itself, at the returned H.
    slow_error : float
        ||A_cr A_rr^{-1} (residual)||_F: the change of A_s that one more fixed-point step
        would make, the order of A_s's error from H's (an estimate, no bound).
    steps : int
    converged : bool
        The residual reached :data:`RESIDUAL_TOL` within :data:`MAX_STEPS` steps.
    """

    chi: float
    H: np.ndarray
    slow: np.ndarray
    fast: np.ndarray
    coupling: np.ndarray
    residual: float
    residual_norm: float
    slow_error: float
    steps: int
    converged: bool

    @property
    def slow_abscissa(self):
        """The largest real part of A_s's eigenvalues."""
        return float(np.linalg.eigvals(self.slow).real.max())


class SlowFastSystem:
    """W^(chi) of a design in the orthonormal consensus basis, split at any chi on demand.

    Parameters
    ----------
    problem, design : the pattern problem and observer design (eq. 26).
    T_list : list of ndarray, optional
        The per-leader T_j (default: the paper's T for every leader).
    structure : ErrorMatrixStructure, optional
        W^(chi)'s Kronecker and low-rank parts (:mod:`ocp.observer.structure`, the paper's
        T only): the splits then run through them (:func:`structured_fast_manifold`).
    """

    def __init__(self, problem, design, T_list=None, structure=None):
        m, N = problem.m, problem.N
        if m < 2:
            raise InputError("a slow-fast split needs m >= 2 leaders (L_1 = 0 otherwise)")
        self.m, self.N = m, N
        _, Ur, self.mu = consensus_basis(design.L1, N)
        self.V = np.hstack([np.ones((m, 1)) / np.sqrt(m), Ur[::N, ::N]])
        self._data = (problem, design, T_list)
        self._dense = None
        self._last = None
        self.structure = structure

    def _dense_blocks(self):
        """(A_0, M^) in the consensus basis, formed on first use: with a structure, only
        :meth:`blocks` and a split that falls back to the dense LU need them."""
        if self._dense is None:
            problem, design, T_list = self._data
            N = self.N
            A0 = consensus_blocks(error_matrix(problem, design, 0.0, T_list), self.V, N)
            Mh = consensus_blocks(coupling_direction(problem, design, T_list), self.V, N)
            Mh[:, :N] = 0.0     # M (1 (x) I) = 0 exactly; the transform's rounding aside
            self._dense = (A0, Mh)
        return self._dense

    def basis(self):
        """(U_c, U_r) = V (x) I_N split into its consensus and disagreement columns: the
        coordinates (c, r) of the blocks are (U_c^T e, U_r^T e)."""
        U = np.kron(self.V, np.eye(self.N))
        return U[:, :self.N], U[:, self.N:]

    def blocks(self, chi):
        """(A_cc, A_cr, A_rc, A_rr) of A(chi) = A_0 - chi M in the consensus basis."""
        A0, Mh = self._dense_blocks()
        A = A0 - chi * Mh
        N = self.N
        return A[:N, :N], A[:N, N:], A[N:, :N], A[N:, N:]

    def split(self, chi, H0=None, max_steps=None, to_floor=False):
        """The :class:`SlowFastSplit` at ``chi``, the fixed point started from ``H0`` (default:
        the last split's H, else -A_rr^{-1} A_rc), of at most ``max_steps`` steps (default
        :data:`MAX_STEPS`), run on to its rounding floor where ``to_floor``."""
        H0 = self._last if H0 is None else H0
        sp = None
        if self.structure is not None:
            try:
                sp = structured_fast_manifold(self.structure.consensus(chi), H0, chi,
                                              max_steps, to_floor)
            except np.linalg.LinAlgError:
                sp = None       # a singular block: the dense LU decides
        if sp is None:
            sp = fast_manifold(*self.blocks(chi), H0=H0, chi=chi, max_steps=max_steps,
                               to_floor=to_floor)
        if sp.converged:
            self._last = sp.H
        return sp



def _fixed_point(residual, correction, X, scale, max_steps=None, to_floor=False):
    """(X, rel, steps, res, corr): X <- X - correction(residual(X)) until the relative
    residual ||residual(X)||_F / scale(X) reaches :data:`RESIDUAL_TOL`, grows a thousandfold
    over its best (diverging), or has not fallen by a tenth in :data:`STALL_STEPS` steps (at
    its rounding level, or contracting too slowly to be of use); at most ``max_steps``
    (default :data:`MAX_STEPS`). ``to_floor``: past :data:`RESIDUAL_TOL` on to the rounding
    floor, where it has not fallen by a tenth in :data:`FLOOR_STALL_STEPS` steps (the
    tolerance is a few units of rounding of the scale, but the residual's own rounding, which
    bounds what the fixed point can resolve, may lie far below it). ``res`` is the residual
    of the X returned and ``corr`` its correction, or None where the loop stopped before
    computing it: a caller that needs them does not pay for them twice."""
    rel, steps, best, since = np.inf, 0, np.inf, 0
    tol, stall = (0.0, FLOOR_STALL_STEPS) if to_floor else (RESIDUAL_TOL, STALL_STEPS)
    kept = None     # [X, rel, res, corr] of the least residual, which a run to the floor returns
    for steps in range(1, (max_steps or MAX_STEPS) + 1):
        res = residual(X)
        rel = float(np.linalg.norm(res) / scale(X))
        state = [X, rel, res, None]
        if to_floor and (kept is None or rel < kept[1]):
            kept = state
        if rel < 0.9 * best:
            best, since = rel, 0
        else:
            since += 1
        if rel <= tol or not rel < 1e3 * best or since >= stall:
            break
        state[3] = correction(res)
        X = X - state[3]
    X, rel, res, corr = kept if kept is not None else state
    return X, rel, steps, res, corr


def coupling_sylvester(As, Af, R):
    """X_sf with A_s^T X_sf + X_sf A_f + R = 0, by the fixed point
    X_sf <- X_sf - (residual) A_f^{-1}: a contraction while A_f is much faster than A_s.

    The fixed point runs on the residual relative to ||R||_F; X is accepted on its
    backward error ||res||_F / (||R||_F + ||X||_F (||A_s||_F + ||A_f||_F)). Where ||A_f||
    is large the rounding of X A_f alone exceeds the first measure's tolerance, though X
    solves an equation within a few thousand units of rounding of the one posed."""
    lu = sla.lu_factor(Af.T, check_finite=False)
    scale = np.linalg.norm(R)
    X, _, _, res, _ = _fixed_point(lambda X: As.T @ X + X @ Af + R,
                                   lambda res: sla.lu_solve(lu, res.T).T,
                                   -sla.lu_solve(lu, R.T).T, lambda X: scale)
    backward = float(np.linalg.norm(res) / (scale + np.linalg.norm(X) * (
        np.linalg.norm(As) + np.linalg.norm(Af))))
    if not backward <= 1e3 * RESIDUAL_TOL:
        raise NumericalFailure(f"the coupling's Sylvester equation did not converge (backward "
                               f"error {backward:.1e})")
    return X


def fast_manifold(Acc, Acr, Arc, Arr, H0=None, chi=None, max_steps=None, to_floor=False):
    """The :class:`SlowFastSplit` of the block matrix [[A_cc, A_cr], [A_rc, A_rr]]: H of the
    Riccati equation A_rc + A_rr H - H A_cc - H A_cr H = 0 by the fixed point
    H <- H - A_rr^{-1} (residual), from ``H0`` (default -A_rr^{-1} A_rc), of at most
    ``max_steps`` steps (default :data:`MAX_STEPS`); ``to_floor``: on past
    :data:`RESIDUAL_TOL` to the residual's rounding floor, which a slow subsystem whose
    eigenvalue's sign is read needs where A_cr A_rr^{-1} amplifies H's error (the A_s of
    large chi and ill-conditioned T_j)."""
    lu = sla.lu_factor(Arr, check_finite=False)
    H, rel, steps, res, slow_error = _manifold(
        Acc, Arc, lambda H: Arr @ H, lambda X: sla.lu_solve(lu, X), lambda X: Acr @ X,
        np.linalg.norm(Arr), H0, max_steps, to_floor)
    return SlowFastSplit(None if chi is None else float(chi), H, Acc + Acr @ H, Arr - H @ Acr,
                         Acr, rel, float(np.linalg.norm(res)), slow_error, steps,
                         bool(rel <= RESIDUAL_TOL))


def structured_fast_manifold(blocks, H0=None, chi=None, max_steps=None, to_floor=False):
    """:func:`fast_manifold` of W^(chi) given as
    :class:`~ocp.observer.structure.ConsensusBlocks`: A_rr applied and solved with block by
    block and through its part of rank r, A_cr through its factors. Each step then costs
    O(m N^3 + m N^2 r) where the dense one costs O(m^2 N^3), and no LU of order (m-1) N is
    formed; A_rr and A_f are formed once, as the split holds them."""
    Acc, Arc, Arr = blocks.acc(), blocks.arc(), blocks.arr()
    H, rel, steps, res, slow_error = _manifold(
        Acc, Arc, blocks.arr_times, blocks.arr_solve, blocks.acr_times, np.linalg.norm(Arr),
        H0, max_steps, to_floor)
    Arr -= (H @ blocks.Pc) @ blocks.Qr.T        # A_f = A_rr - H A_cr, in place
    return SlowFastSplit(None if chi is None else float(chi), H, Acc + blocks.acr_times(H),
                         Arr, blocks.acr(), rel, float(np.linalg.norm(res)), slow_error,
                         steps, bool(rel <= RESIDUAL_TOL))


def _manifold(Acc, Arc, arr_times, arr_solve, acr_times, r_norm, H0, max_steps, to_floor):
    """(H, rel, steps, residual, slow_error) of the fixed point of :func:`fast_manifold`,
    with A_rr, A_rr^{-1} and A_cr given as the operations ``arr_times``, ``arr_solve`` and
    ``acr_times`` and ||A_rr||_F as ``r_norm``."""
    H = -arr_solve(Arc) if H0 is None else np.array(H0, dtype=float)
    scale = np.linalg.norm(Arc)
    H, rel, steps, res, corr = _fixed_point(
        lambda H: Arc + arr_times(H) - H @ (Acc + acr_times(H)), arr_solve, H,
        lambda H: r_norm * np.linalg.norm(H) + scale, max_steps, to_floor)
    slow_error = float(np.linalg.norm(acr_times(arr_solve(res) if corr is None else corr)))
    return H, rel, steps, res, slow_error


def refine_fast_manifold(sp, R, Arr):
    """The correction D of sp.H (H + D, kept as two floats, is the refined fast manifold) for
    the split ``sp`` of a block matrix with disagreement block ``Arr``, given the Riccati
    residual R of sp.H computed more accurately than in double (e.g. in multi-float): D
    solves the linearised equation A_f D - D A_s = -R by the fixed point
    D <- D - A_rr^{-1} (A_f D - D A_s + R)."""
    lu = sla.lu_factor(Arr, check_finite=False)
    scale = np.linalg.norm(R)
    D, _, _, _, _ = _fixed_point(lambda D: sp.fast @ D - D @ sp.slow + R,
                                 lambda res: sla.lu_solve(lu, res), -sla.lu_solve(lu, R),
                                 lambda D: scale)
    return D


def dominating_weight(Q, cross_norm, factor):
    """(beta, lambda_min, Q_Z) for the fast block of a split Lyapunov matrix: Q_Z =
    -(Q + Q^T) with Q = (P (x) Z) A_f, and beta = factor ||C|| / lambda_min(Q_Z) (``cross_norm``
    = ||C||_2 of the slow-fast cross term), the weight at which beta Q_Z dominates C by
    ``factor``; beta is None where Q_Z is not positive definite."""
    QZ = -(Q + Q.T)
    lz = float(np.linalg.eigvalsh(QZ)[0])
    return (factor * cross_norm / lz if lz > 0 else None), lz, QZ


def split_lyapunov(As, Af, Acr, m, Z=None, weight=None):
    """(X~, lam, level): the Lyapunov matrix of [[A_s, A_cr], [0, A_f]] (see the module),

        X~ = [[X_s, X_sf], [X_sf^T, beta P (x) Z]],

    with lambda_min of -(X~ A~ + A~^T X~) in double and its rounding level; X~ is None where
    Q_Z = -(P (x) Z) A_f - A_f^T (P (x) Z) is not positive definite (no beta makes the fast
    block so). Z defaults to I_N, the weight P of the disagreement coordinates to I_{m-1}
    (right for an orthonormal basis; for r = x_k - x_1, k >= 2, it is I - 1 1^T / m, the
    same quadratic form).

    Raises
    ------
    numpy.linalg.LinAlgError, NumericalFailure
        The slow Lyapunov or the coupling's Sylvester equation has no solution.
    """
    N = As.shape[0]
    Xs = sla.solve_continuous_lyapunov(As.T, -np.eye(N))
    Xs = (Xs + Xs.T) / 2
    Xsf = coupling_sylvester(As, Af, Xs @ Acr)
    C = Acr.T @ Xsf
    C = C + C.T
    IZ = np.kron(np.eye(m - 1) if weight is None else weight, np.eye(N) if Z is None else Z)
    beta, lz, QZ = dominating_weight(IZ @ Af, norm_2(C), 2.0)
    if beta is None:
        return None, lz, rounding_level(QZ.shape[0], np.linalg.norm(QZ, 1))
    Xt = np.block([[Xs, Xsf], [Xsf.T, beta * IZ]])
    At = np.block([[As, Acr], [np.zeros((Af.shape[0], N)), Af]])
    Q = Xt @ At
    Q = -(Q + Q.T)
    lam = float(np.linalg.eigvalsh(Q)[0])
    return Xt, lam, rounding_level(Q.shape[0], np.linalg.norm(Q, 1))
