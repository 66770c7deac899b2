"""Where the routes to the stabilizing CARE solution start (eq. 7): scipy's Schur solver, a
regularised CARE, the dual CARE, Bass's formula, and the fallback chain that tries them.
"""

import numpy as np
import scipy.linalg as sla

from ..errors import reraise_input_error
from ..linalg import spectral_abscissa
from ..rounding import pivot_floor
from .routes import HAVE_EXTENDED, dual_care, newton_kleinman

__all__ = ["stabilizing_care", "HAMILTONIAN_R_COND"]


class _Stabilizes:
    """P -> whether A - B R^{-1} B^T P is Hurwitz (False for a non-finite P)."""

    def __init__(self, A, B, R):
        self.A, self.B, self.R = A, B, R

    def __call__(self, P):
        if not np.all(np.isfinite(P)):
            return False
        return spectral_abscissa(self.A - self.B @ np.linalg.solve(self.R, self.B.T @ P)) < 0


def stabilizing_care(A, B, Q, R, *, schur=True, fallbacks=True, newton=True, hamiltonian=True):
    """Stabilizing solution of an observable CARE with a fallback chain.

    1. (``schur``) scipy's Schur-based solver, then Newton refinement;
    2. (``fallbacks``) if it fails or does not stabilize: a stabilizing start from the
       CARE with Q + f ||Q|| I (f = 1, 3, 10), then Newton (Kleinman's
       iteration converges from any stabilizing start); with an extended
       type available, a start whose closed loop cannot be judged in double
       (||P0|| near 1/eps) is accepted too and left to
       :func:`extended_defect_correction`;
    3. the dual CARE for X = P^{-1} (well scaled when P is huge), start P0 = X^{-1};
       when X is singular to working precision the CARE has no double-precision
       solution and the note says so;
    4. Bass's formula for a stabilizing gain, then Newton.

    With ``newton=False`` the start itself is returned, unrefined.
    """
    notes = []
    n = A.shape[0]
    if n == 0:
        return np.zeros((0, 0)), "trivial", []
    stabilizes = _Stabilizes(A, B, R)
    start = None
    if schur:
        start = _schur_start(A, B, Q, R, stabilizes, notes, hamiltonian)
    for make in ((_regularised_start, _dual_start, _bass_start) if fallbacks else ()):
        if start is not None:
            break
        start = make(A, B, Q, R, stabilizes, notes)
    if start is None:
        return None, "failed", notes
    method, P0 = start
    if not newton:
        return P0, method, notes
    P, hist = newton_kleinman(A, B, Q, R, P0)
    notes.append(f"Newton-Kleinman: {len(hist) - 1} steps, relative residual "
                 f"{hist[0]:.1e} -> {hist[-1]:.1e}")
    return P, method + "+newton", notes


#: Largest condition number of R for which the start comes from the Hamiltonian's Schur form
#: (which forms B R^{-1} B^T) rather than from scipy's QZ of the extended pencil.
HAMILTONIAN_R_COND = 1e4


def _hamiltonian_schur_start(A, B, Q, R, stabilizes, notes):
    """P0 = U21 U11^{-1} from the ordered real Schur form of H = [[A, -G], [-Q, -A^T]],
    G = B R^{-1} B^T, its n stable eigenvalues first.

    One real Schur decomposition of order 2n: several times cheaper than scipy's QZ of the
    (2n + m) extended pencil, which it replaces where R is well conditioned (forming G is
    then harmless); Newton-Kleinman refines either start. None (with a note) when H does not
    have exactly n eigenvalues in the open left half-plane or U11 is singular.
    """
    n = A.shape[0]
    if np.linalg.cond(R) > HAMILTONIAN_R_COND:
        return None
    G = B @ np.linalg.solve(R, B.T)
    H = np.block([[A, -(G + G.T) / 2], [-Q, -A.T]])
    try:
        _, Z, sdim = sla.schur(H, output="real", sort="lhp")
        if sdim != n:
            notes.append(f"Hamiltonian has {sdim} stable eigenvalues, not {n}")
            return None
        P0 = np.linalg.solve(Z[:n, :n].T, Z[n:, :n].T).T
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        notes.append(f"Hamiltonian Schur start failed: {exc}")
        return None
    P0 = (P0 + P0.T) / 2
    if stabilizes(P0):
        return "hamiltonian-schur", P0
    notes.append("the Hamiltonian's stable invariant subspace gave a non-stabilizing P")
    return None


def _schur_start(A, B, Q, R, stabilizes, notes, hamiltonian=True):
    start = _hamiltonian_schur_start(A, B, Q, R, stabilizes, notes) if hamiltonian else None
    if start is not None:
        return start
    try:
        P0 = sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        notes.append(f"scipy CARE failed: {exc}")
        return None
    if stabilizes(P0):
        return "scipy-schur", P0
    notes.append("scipy CARE returned a non-stabilizing solution")
    return None


def _regularised_start(A, B, Q, R, stabilizes, notes):
    """A stabilizing start from the CARE with Q + f ||Q|| I (f = 1, 3, 10), one continuation
    step towards Q; with an extended type, an unverifiable start (||P0|| near 1/eps) too.

    On ill-conditioned grids scipy can find no finite solution at f = 1 and one at f = 3, and
    Newton from the regularised start straight to Q can stall where the continuation step
    through Q + 0.1 f ||Q|| I does not.
    """
    n = A.shape[0]
    q = max(np.linalg.norm(Q, 2), 1.0)
    for f in (1.0, 3.0, 10.0):
        try:
            P0 = sla.solve_continuous_are(A, B, Q + f * q * np.eye(n), R)
        except (np.linalg.LinAlgError, ValueError) as exc:
            reraise_input_error(exc)
            notes.append(f"regularised CARE (Q + {f:g} ||Q|| I) failed: {exc}")
            continue
        if stabilizes(P0):
            P1, _ = newton_kleinman(A, B, Q + 0.1 * f * q * np.eye(n), R, P0)
            if stabilizes(P1):
                P0 = P1
            return "regularised-start", P0
        if HAVE_EXTENDED and np.all(np.isfinite(P0)):
            # with ||P0|| near 1/eps the eigenvalues of A - G P0 are themselves at rounding
            # level; the extended-precision defect correction can converge from such starts,
            # and the final checks decide
            notes.append(f"regularised start (Q + {f:g} ||Q|| I) not verified stabilizing in "
                         f"double (||P0|| = {np.linalg.norm(P0, 2):.1e}); left to the "
                         "extended-precision refinement")
            return "regularised-start-unverified", P0
        notes.append(f"regularised CARE (Q + {f:g} ||Q|| I) does not stabilize")
    return None


def _dual_start(A, B, Q, R, stabilizes, notes):
    """P0 = X^{-1} from the dual CARE (-A^T)^T X + X (-A^T) - X Q X + B R^{-1} B^T = 0, whose
    stabilizing solution has closed loop -(A^T + Q X) ~ -(A - G P)^T (Hurwitz iff P's is).
    It stays well scaled when P is huge (weakly controllable unstable modes)."""
    n = A.shape[0]
    try:
        X = dual_care(A, B @ np.linalg.solve(R, B.T), Q)
        lx = np.linalg.eigvalsh(X)
        floor_x = pivot_floor(n, lx[-1])
        if lx[0] > floor_x:
            P0 = np.linalg.inv(X)
            if stabilizes(P0):
                return "dual-start", (P0 + P0.T) / 2
            notes.append("dual CARE start P = X^{-1} does not stabilize numerically")
        else:
            notes.append(
                f"no start in double from the dual CARE: X = P^-1 has "
                f"lambda_min(X) = {lx[0]:.1e} at the rounding level of ||X|| = {lx[-1]:.1e}, so "
                f"||P|| >= {1 / floor_x:.1e} if it exists (some unstable modes are nearly "
                "uncontrollable; leaders near them would shrink P)")
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        notes.append(f"dual CARE failed: {exc}")
    return None


def _bass_start(A, B, Q, R, stabilizes, notes):
    """Bass's stabilizing gain K = B^T Z^{-1}, realised as a start P0 by one Lyapunov solve."""
    n = A.shape[0]
    beta = max(spectral_abscissa(A), 0.0) + 1.0
    Z = sla.solve_continuous_lyapunov(A + beta * np.eye(n), 2 * B @ B.T)
    K0 = B.T @ np.linalg.inv(Z)
    Ac = A - B @ K0
    if spectral_abscissa(Ac) < 0:
        P0 = sla.solve_continuous_lyapunov(Ac.T, -(Q + K0.T @ R @ K0))
        return "bass-start", (P0 + P0.T) / 2
    notes.append("Bass's stabilizing gain did not stabilize numerically")
    return None
