"""Rank, kernel and invariant-subspace decisions with norm-scaled tolerances.

Every decision here compares singular values against ``rtol * scale`` where
``scale`` is the norm of the *original* data (not of an intermediate product
that may itself be numerically zero), so a relative tolerance never decides
on a matrix that is zero up to rounding.
"""

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla

from .rounding import EPS, eigenvalue_rounding_level
from .settings import DEFAULTS

__all__ = ["DEFAULT_RTOL", "orth_kernel", "numerical_rank", "symmetric_part",
           "unobservable_subspace", "cluster_eigenvalues", "pbh_symmetric",
           "spectral_abscissa", "abscissa_with_level", "scalar_multiple_of_identity", "eigenvalue_condition",
           "eigenvalue_level", "norm_2", "cayley_eigenpairs", "CayleyPairs"]

#: Default relative tolerance for rank decisions (times the data's norm).
DEFAULT_RTOL = DEFAULTS.rank_rtol


def _scale(*mats):
    s = max((np.linalg.norm(M, 2) if M.size else 0.0) for M in mats)
    return s if s > 0 else 1.0


def numerical_rank(M, scale=None, rtol=DEFAULT_RTOL):
    """Number of singular values of ``M`` above ``rtol * scale``."""
    M = np.atleast_2d(M)
    if M.size == 0:
        return 0
    scale = _scale(M) if scale is None else scale
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > rtol * scale))


def orth_kernel(M, scale=None, rtol=DEFAULT_RTOL):
    """Orthonormal basis (columns) of the numerical kernel of ``M``.

    Singular values below ``rtol * scale`` count as zero; ``scale`` defaults
    to ``||M||_2`` and should be passed when ``M`` is a product that may
    itself be tiny.
    """
    M = np.atleast_2d(np.asarray(M, dtype=float))
    ncol = M.shape[1]
    if M.shape[0] == 0:
        return np.eye(ncol)
    scale = _scale(M) if scale is None else scale
    _, s, vt = np.linalg.svd(M, full_matrices=True)
    rank = int(np.sum(s > rtol * scale))
    return vt[rank:].T.copy()


def unobservable_subspace(A, C, rtol=DEFAULT_RTOL):
    """Orthonormal basis of the unobservable subspace of the pair (C, A).

    The unobservable subspace is the largest A-invariant subspace contained in
    ker C. It is computed by the orthogonal subspace recursion
    ``N_0 = ker C``, ``N_{k+1} = {x in N_k : A x in N_k}`` (the dual of the
    controllability staircase), each step an SVD of an n x dim(N_k) matrix
    with a tolerance scaled by ``||A||`` and ``||C||``. No Krylov matrix is
    formed.

    Returns
    -------
    ndarray, shape (n, k)
        Orthonormal columns spanning the subspace (k = 0 if observable).
    """
    A = np.asarray(A, dtype=float)
    C = np.atleast_2d(np.asarray(C, dtype=float))
    n = A.shape[0]
    V = orth_kernel(C, scale=_scale(C), rtol=rtol)
    a_scale = _scale(A)
    for _ in range(n + 1):
        if V.shape[1] == 0:
            return V
        AV = A @ V
        resid = AV - V @ (V.T @ AV)
        Y = orth_kernel(resid, scale=a_scale, rtol=rtol)
        if Y.shape[1] == V.shape[1]:
            return V
        V, _ = np.linalg.qr(V @ Y) if Y.shape[1] else (np.zeros((n, 0)), None)
    return V


def cluster_eigenvalues(w, tol):
    """Group sorted real eigenvalues into clusters whose gaps are <= tol.

    Returns a list of index arrays into ``w`` (which must be sorted ascending).
    """
    groups, start = [], 0
    for i in range(1, len(w) + 1):
        if i == len(w) or w[i] - w[i - 1] > tol:
            groups.append(np.arange(start, i))
            start = i
    return groups


def pbh_symmetric(S, M, rtol=DEFAULT_RTOL):
    """PBH test for a symmetric matrix S against a matrix M on its eigenspaces.

    For symmetric S the eigenspaces are orthogonal and well conditioned, so
    the Popov-Belevitch-Hautus test reduces to: for every eigenvalue mu of S
    with orthonormal eigenspace basis V_mu, ``M @ V_mu`` must have full column
    rank. With ``M = B.T`` this tests controllability of (S, B); with
    ``M = C`` observability of (S, C).

    Returns
    -------
    list of (mu, V_mu, deficiency)
        One entry per eigenvalue at which the rank test fails; empty if the
        pair is controllable/observable.
    """
    S = np.asarray(S, dtype=float)
    w, U = np.linalg.eigh(S)
    scale = max(_scale(S), 1.0)
    failing = []
    m_scale = _scale(M)
    for idx in cluster_eigenvalues(w, 1e-8 * scale):
        V = U[:, idx]
        r = numerical_rank(M @ V, scale=m_scale, rtol=rtol)
        if r < len(idx):
            failing.append((float(np.mean(w[idx])), V, len(idx) - r))
    return failing


def scalar_multiple_of_identity(T):
    """Whether the float T is exactly t I (t > 0)."""
    t = T[0, 0]
    return bool(t > 0 and np.array_equal(T, t * np.eye(T.shape[0])))


def symmetric_part(M):
    """(M + M^T) / 2: what a symmetric eigen-solver or a PSD test actually looks at."""
    return (M + M.T) / 2


def spectral_abscissa(A):
    """Largest real part of the eigenvalues of A."""
    return float(np.max(np.linalg.eigvals(A).real))


def abscissa_with_level(A):
    """(spectral abscissa of A, :func:`eigenvalue_rounding_level` of A): an abscissa whose
    magnitude is below the level does not decide whether A is Hurwitz."""
    return spectral_abscissa(A), eigenvalue_rounding_level(A)


def eigenvalue_condition(W, lam, steps=3):
    """1 / |y^H x| for the unit right and left eigenvectors x, y of W at its eigenvalue lam.

    Both by inverse iteration on one LU factorisation of W - lam I (shifted off lam by
    eps ||W||, so the factors are finite): a few O(n^2) solves after one O(n^3) LU, instead
    of the full eigenvector matrices, which cost a dense eigendecomposition with vectors on
    every call of the threshold search. The iterations start from a seeded random vector.
    """
    n = W.shape[0]
    shift = lam + np.finfo(float).eps * np.linalg.norm(W, 1)
    lu = sla.lu_factor(W.astype(complex) - shift * np.eye(n))
    x = np.random.default_rng(0).normal(size=n).astype(complex)
    y = x.copy()
    for _ in range(steps):
        x = sla.lu_solve(lu, x)
        x /= np.linalg.norm(x)
        y = sla.lu_solve(lu, y, trans=2)     # (W - lam I)^H y = previous y
        y /= np.linalg.norm(y)
    return 1.0 / max(abs(np.vdot(y, x)), 1e-300)


#: Below this order the 2-norm is taken from the full SVD.
_NORM2_DENSE_MAX = 200
#: Most ARPACK restarts before :func:`norm_2` takes the dense route instead. A largest
#: singular value of high multiplicity (L_1 (x) I repeats each of L_1's eigenvalues N times)
#: can keep Lanczos from converging to working precision for thousands of restarts, minutes
#: at order 1360, where the singular values alone cost a bounded O(n^3).
NORM2_MAX_RESTARTS = 30


def norm_2(A):
    """||A||_2, the largest singular value: by Lanczos bidiagonalisation (ARPACK ``svds``,
    k = 1, to working precision; a seeded start) above order 200, where a few matrix-vector
    products cost far less than the full SVD; the full SVD below, and where ARPACK has not
    converged within :data:`NORM2_MAX_RESTARTS` restarts."""
    A = np.asarray(A)
    if min(A.shape) <= _NORM2_DENSE_MAX:
        return float(np.linalg.norm(A, 2))
    try:
        from scipy.sparse.linalg import ArpackNoConvergence, svds
        return float(svds(A, k=1, return_singular_vectors=False, tol=0,
                          maxiter=NORM2_MAX_RESTARTS,
                          random_state=np.random.default_rng(0))[0])
    except ArpackNoConvergence:
        return float(np.linalg.norm(A, 2))


def eigenvalue_level(W, lam):
    """10 eps ||W||_2 kappa(lam): the rounding level of one simple eigenvalue lam of W, with
    kappa its condition (:func:`eigenvalue_condition`); sharper than the norm-wise
    :func:`eigenvalue_rounding_level` for a well-conditioned eigenvalue."""
    return 10 * EPS * norm_2(W) * eigenvalue_condition(W, lam)


#: ARPACK restarts :func:`cayley_eigenpairs` gets: a count of work, the same on every machine.
CAYLEY_MAX_RESTARTS = 30
#: ... and the relative accuracy of its Ritz values (the residuals are computed from W).
CAYLEY_RITZ_TOL = 1e-8


#: Relative distance within which a left Ritz value is the partner of a right one.
CAYLEY_PARTNER_RTOL = 1e-6


def _real_times(W, V):
    """W @ V for a real W and complex V, without a complex copy of W."""
    return W @ V.real + 1j * (W @ V.imag)


@dataclass(frozen=True)
class CayleyPairs:
    """Ritz pairs of W from its Cayley transform (:func:`cayley_eigenpairs`).

    Attributes
    ----------
    values : ndarray
        The Ritz values lam_i of W.
    residuals : ndarray
        ||W x_i - lam_i x_i|| / ||x_i||, computed from W.
    """

    values: np.ndarray
    residuals: np.ndarray
    _vectors: np.ndarray = field(repr=False)
    _solve_transpose: object = field(repr=False)
    _sigma: float = 1.0

    def conditions(self, max_restarts=CAYLEY_MAX_RESTARTS):
        """1 / |y_i^T x_i| for unit right and left Ritz vectors x_i, y_i: the condition of
        each value, as :func:`eigenvalue_condition` gives it. The left vectors are those of
        C^T = I + 2 sigma (W - sigma I)^{-T}, whose eigenvalues are C's, with the reading's
        own factorisation: about the cost of the right ones, where inverse iteration at lam
        needs a complex LU of W - lam I (four real ones). inf for a value whose left partner
        is not found within :data:`CAYLEY_PARTNER_RTOL`, or where ARPACK does not converge."""
        from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs
        sigma, n = self._sigma, self._vectors.shape[0]
        mu = (self.values + sigma) / (self.values - sigma)
        op = LinearOperator((n, n), dtype=float,
                            matvec=lambda x: x + 2 * sigma * self._solve_transpose(x))
        try:
            nu, Y = eigs(op, k=len(mu), which="LM", v0=np.full(n, n ** -0.5),
                         maxiter=max_restarts, tol=CAYLEY_RITZ_TOL)
        except ArpackNoConvergence:
            return np.full(len(mu), np.inf)
        X = self._vectors / np.linalg.norm(self._vectors, axis=0)
        Y = Y / np.linalg.norm(Y, axis=0)
        out = np.full(len(mu), np.inf)
        for i, m in enumerate(mu):
            j = int(np.argmin(np.abs(nu - m)))
            if abs(nu[j] - m) <= CAYLEY_PARTNER_RTOL * abs(m):
                # y^T W = lam y^T: conj(y) is the left eigenvector, so no conjugate here
                out[i] = 1.0 / max(abs(np.dot(Y[:, j], X[:, i])), 1e-300)
        return out


def cayley_eigenpairs(W, k=2, sigma=1.0, max_restarts=CAYLEY_MAX_RESTARTS, solver=None):
    """:class:`CayleyPairs` of k eigenvalues of W near the right half-plane, by ARPACK on
    the Cayley transform C = (W - sigma I)^{-1} (W + sigma I) = I + 2 sigma (W - sigma I)^{-1};
    None where ARPACK does not converge within ``max_restarts`` restarts or the
    factorisation fails.

    C has the eigenvalues mu = (lam + sigma) / (lam - sigma), and |mu| > 1 exactly where
    Re lam > 0 (sigma > 0): its largest ones in modulus are W's eigenvalues right of, or
    nearest to, the imaginary axis at a distance of order sigma. Unlike the rightmost
    eigenvalues of W itself, which sit in a cluster much narrower than W's spectrum when the
    coupling's eigenvalues run to chi ||M||, they are well separated, so a few dozen
    products find them (Meerbergen & Roose, IMA J. Numer. Anal. 16, 1996). The start vector
    is fixed, so the same W gives the same pairs.

    ``solver``, where given, solves with W - sigma I and its transpose (``solve``,
    ``solve_transpose``; e.g. :class:`ocp.observer.structure.ShiftedSolver`, through the
    matrix's structure); otherwise one dense LU of W - sigma I does. The residuals are
    computed from W: a Ritz value with a small residual is an eigenvalue of a nearby
    matrix, but not necessarily the rightmost eigenvalue of W.
    """
    from scipy.sparse.linalg import ArpackNoConvergence, LinearOperator, eigs
    n = W.shape[0]
    if solver is None:
        try:
            lu = sla.lu_factor(W - sigma * np.eye(n), check_finite=False)
        except (ValueError, np.linalg.LinAlgError):
            return None

        def matvec(x):
            return sla.lu_solve(lu, W @ x + sigma * x, check_finite=False)

        def solve_t(x):
            return sla.lu_solve(lu, x, trans=1, check_finite=False)
    else:
        def matvec(x):
            return x + 2 * sigma * solver.solve(x)
        solve_t = solver.solve_transpose
    try:
        mu, V = eigs(LinearOperator((n, n), dtype=float, matvec=matvec), k=k, which="LM",
                     v0=np.full(n, n ** -0.5), maxiter=max_restarts, tol=CAYLEY_RITZ_TOL)
    except ArpackNoConvergence:
        return None
    if not np.all(np.isfinite(mu)) or np.any(mu == 1):
        return None
    lam = sigma * (mu + 1) / (mu - 1)
    res = np.linalg.norm(_real_times(W, V) - V * lam, axis=0) / np.linalg.norm(V, axis=0)
    return CayleyPairs(lam, res, V, solve_t, sigma)
