"""The condition of P^- (eq. 7) and the comparison with scipy's CARE solver."""

import numpy as np
import scipy.linalg as sla

from ..errors import NumericalFailure, reraise_input_error
from ..linalg import spectral_abscissa
from .routes import care_residual, relative_residual_norm, validate_are

__all__ = ["care_condition", "compare_with_scipy_care"]


class _Lyapunov:
    """Omega(X) = Ac^T X + X Ac and its adjoint Ac X + X Ac^T, inverted on one real Schur form
    of Ac (LAPACK trsyl): each solve costs two products and a triangular Sylvester solve."""

    def __init__(self, Ac):
        self.T, self.U = sla.schur(Ac, output="real")

    def _solve(self, C, trana, tranb):
        Ct = self.U.T @ C @ self.U
        X, scale, info = sla.lapack.dtrsyl(self.T, self.T, Ct, trana=trana, tranb=tranb)
        if info < 0:
            raise NumericalFailure(f"trsyl failed (info {info})")
        return self.U @ (X / scale) @ self.U.T

    def inv(self, C):
        return self._solve(C, "T", "N")

    def inv_adjoint(self, C):
        return self._solve(C, "N", "T")


def _operator_norm(op, adjoint, n, rng, iterations, rtol=1e-3):
    """||op||_2 in the Frobenius inner product, by power iteration on adjoint(op(.)) from a
    seeded random symmetric start (a lower bound that converges from below), at most
    ``iterations`` steps, stopping once a step raises the estimate by less than ``rtol`` of
    it."""
    Z = rng.normal(size=(n, n))
    Z = (Z + Z.T) / 2
    Z /= np.linalg.norm(Z)
    est = 0.0
    for _ in range(iterations):
        Y = op(Z)
        prev, est = est, float(np.linalg.norm(Y))
        if est - prev <= rtol * est:
            break
        Z = adjoint(Y)
        nz = np.linalg.norm(Z)
        if not np.isfinite(nz) or nz == 0:
            return est if np.isfinite(est) else np.inf
        Z /= nz
    return est


def care_condition(A, B, Q, R, P, iterations=8, seed=0):
    """An estimate of the relative condition number of the stabilizing CARE solution P.

    Byers' condition number as Kenney and Hewer write it: with G = B R^{-1} B^T, the closed
    loop Ac = A - G P and Omega(Z) = Ac^T Z + Z Ac,

        kappa = (||Omega^{-1}|| ||Q|| + ||Theta|| ||A|| + ||Pi|| ||G||) / ||P||,

    Theta(Z) = Omega^{-1}(Z^T P + P Z), Pi(Z) = Omega^{-1}(P Z P), the operator norms induced
    by the Frobenius norm, each estimated by ``iterations`` steps of the power method on the
    operator's adjoint times itself (Lyapunov solves on one Schur form of Ac). A relative
    perturbation eps of A, G and Q moves P by up to about kappa eps (first order).

    Parameters
    ----------
    A, B, Q, R : array_like
        The CARE A^T P + P A - P B R^{-1} B^T P + Q = 0: n x n, n x m, n x n, m x m.
    P : array_like
        Its stabilizing solution, n x n.
    iterations : int
        Power-method steps per operator norm.
    seed : int
        Seed of the power method's random start (``numpy.random.default_rng``).

    Returns
    -------
    float
        kappa; inf when Ac is not Hurwitz (the condition number is then not defined).

    References
    ----------
    R. Byers, "Numerical condition of the algebraic Riccati equation", Contemp. Math. 47
    (1985). C. Kenney, G. Hewer, "The sensitivity of the algebraic and differential Riccati
    equations", SIAM J. Control Optim. 28 (1990).

    Examples
    --------
    A scalar CARE a p + p a - p^2 + q = 0 has p = a + sqrt(a^2 + q) and, with d = sqrt(a^2 + q),
    kappa = (q / (2 d) + 2 |a| p / (2 d) + p^2 / (2 d)) / p:

    >>> import numpy as np
    >>> a, q = 1.0, 3.0
    >>> p = a + np.sqrt(a * a + q); d = np.sqrt(a * a + q)
    >>> k = care_condition([[a]], [[1.0]], [[q]], [[1.0]], [[p]])
    >>> exact = (q / (2 * d) + 2 * abs(a) * p / (2 * d) + p * p / (2 * d)) / p
    >>> bool(abs(k - exact) <= 1e-12 * exact)
    True
    """
    A, B, Q, R, P = (np.atleast_2d(np.asarray(M, dtype=float)) for M in (A, B, Q, R, P))
    n = A.shape[0]
    G = B @ np.linalg.solve(R, B.T)
    Ac = A - G @ P
    if n == 0 or not spectral_abscissa(Ac) < 0:
        return np.inf
    lyap = _Lyapunov(Ac)
    rng = np.random.default_rng(seed)
    omega = _operator_norm(lyap.inv, lyap.inv_adjoint, n, rng, iterations)
    theta = _operator_norm(lambda Z: lyap.inv(Z.T @ P + P @ Z),
                           lambda W: 2 * P @ lyap.inv_adjoint(W), n, rng, iterations)
    pi = _operator_norm(lambda Z: lyap.inv(P @ Z @ P),
                        lambda W: P @ lyap.inv_adjoint(W) @ P, n, rng, iterations)
    nP = max(np.linalg.norm(P, "fro"), np.finfo(float).tiny)
    return float((omega * np.linalg.norm(Q, "fro") + theta * np.linalg.norm(A, "fro")
                  + pi * np.linalg.norm(G, "fro")) / nP)


def compare_with_scipy_care(A, B, Q, R, P):
    """Call ``scipy.linalg.solve_continuous_are`` directly on (A, B, Q, R) and compare.

    The direct call ignores that (A, Q) is not detectable. Returns a dict with
    ``status`` ("solved" or the error text), ``difference`` ||P_scipy - P||_F /
    ||P||_F, ``relative_residual`` of scipy's P, and the eigenvalue of smallest
    modulus each leaves in the closed loop.
    """
    A, B, Q, R = validate_are(A, B, Q, R)
    out = {"status": "solved", "difference": None, "relative_residual": None,
           "closest_to_zero_scipy": None, "closest_to_zero_minimal": None}

    def smallest(Pm):
        w = np.linalg.eigvals(A - B @ np.linalg.solve(R, B.T @ Pm))
        z = w[np.argmin(np.abs(w))]
        return [float(z.real), float(z.imag)]

    out["closest_to_zero_minimal"] = smallest(P)
    try:
        Ps = sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        reraise_input_error(exc)
        out["status"] = f"failed: {exc}"
        return out
    if not np.all(np.isfinite(Ps)):
        out["status"] = "failed: non-finite solution"
        return out
    out["difference"] = float(np.linalg.norm(Ps - P) / max(np.linalg.norm(P), 1e-300))
    out["relative_residual"] = relative_residual_norm(care_residual(A, B, Q, R, Ps), Ps, Q)
    out["closest_to_zero_scipy"] = smallest(Ps)
    return out
