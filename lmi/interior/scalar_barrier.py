"""An interior point method in one variable for the one-variable LMIs of the chi ladder.

The Schur-complement condition (15) and the fixed-T condition (14) each ask for the
smallest c with F(c) = c E - F0 positive definite, E = blkdiag(0, I_k): one Cholesky per
step, and a bracket on the optimum at every iterate (:func:`scalar_lmi_barrier`).
"""

from dataclasses import dataclass

import numpy as np
from scipy.linalg.lapack import dpotrf as _potrf, dpotri as _potri

from ocp import clock
from ocp.errors import InputError, InvalidMatrixError
from .newton import cholesky_ok, first_feasible_doubling

__all__ = ["scalar_lmi_barrier", "ScalarLMIResult"]


@dataclass(frozen=True)
class ScalarLMIResult:
    """A point of :func:`scalar_lmi_barrier`.

    ``c`` is strictly feasible (F(c) positive definite by Cholesky), so it bounds the optimum
    c* from above; ``lower_bound`` = c - tr(F^{-1} E) / tr((F^{-1} E)^2) bounds it from
    below (see :func:`scalar_lmi_barrier`). ``status``: "converged" (the bracket is within
    ``tol`` of |c|), "max_steps" (a feasible point; the bracket as reported)
    or "infeasible" (``c`` is None, ``reason`` says why).
    """

    c: float
    lower_bound: float
    status: str
    steps: int
    seconds: float
    reason: str = None

    @property
    def gap(self):
        """Width of the bracket [lower_bound, c] on the optimum."""
        return None if self.c is None else self.c - self.lower_bound


def _scalar_lmi_oracle(F0, k):
    """c -> (g, h) = (tr(F^{-1} E), tr((F^{-1} E)^2)) of F(c) = c E - F0, or None where the
    Cholesky factorisation fails (F(c) not positive definite).

    E selects the trailing k x k block, so with F = L L^T the block (F^{-1})_22 is
    (L_22 L_22^T)^{-1}: one Cholesky of F and one triangular inverse of order k.
    """
    n = F0.shape[0]
    sel = np.arange(n - k, n)

    def oracle(c):
        # F0 is symmetric, so -F0's transpose is F in LAPACK's column order: no copy
        F = (-F0).T
        F[sel, sel] += c
        L, info = _potrf(F, lower=1, clean=1, overwrite_a=1)
        if info != 0:
            return None
        # clean=1 zeroed L's upper triangle, so Zi below is the lower triangle of
        # (F^{-1})_22 and zeros: its squares sum to (h + the diagonal's) / 2
        Zi, info = _potri(np.asfortranarray(L[n - k:, n - k:]), lower=1, overwrite_c=1)
        if info != 0:
            return None
        d = np.diagonal(Zi)
        g, h = float(d.sum()), float(2.0 * np.sum(Zi * Zi) - d @ d)
        return (g, h) if np.isfinite(g) and np.isfinite(h) and g > 0 and h > 0 else None
    return oracle


def scalar_lmi_barrier(F0, k=None, *, tol=1e-9, max_steps=200, max_doublings=200):
    """Minimal c with F(c) = c E - F0 positive definite, E = blkdiag(0, I_k): an interior point
    method in one variable.

    The LMI in one scalar variable of the Schur condition (15) and of the fixed-T condition
    (14). With S0 = F0_22 + F0_21 (-F0_11)^{-1} F0_12, F(c) > 0 iff -F0_11 > 0 and
    c I - S0 > 0, so c* = lambda_max(S0) and (F(c)^{-1})_22 = (c I - S0)^{-1} has
    eigenvalues 1 / d_i, d_i = c - lambda_i(S0). The log-det barrier's derivatives
    g = tr(F^{-1} E) = sum 1/d_i and h = tr((F^{-1} E)^2) = sum 1/d_i^2 bracket the
    distance to the optimum,

        1 / sqrt(h) <= c - c* <= g / h   (<= k / g, the duality gap at Z = F^{-1} / g),

    so every iterate is strictly feasible and carries its own bound. Each step tries
    c - 0.99 g / h (exact for a single or a repeated top eigenvalue); a trial whose Cholesky
    fails shrinks the step geometrically towards the Dikin step 1 / sqrt(h), which is
    feasible by the bracket. One step costs one Cholesky of F and one triangular inverse of
    order k: no Nesterov-Todd scaling, SVD or svec'd KKT system, which is what an SDP
    solver pays per iteration for the same LMI.

    Parameters
    ----------
    F0 : (n, n) symmetric array
    k : int, optional
        Order of the trailing block multiplied by c (default n: E = I).
    tol : float
        Stop when the bracket g / h is below ``tol * max(|c|, 1)``.
    max_steps : int
        Most steps (Cholesky factorisations after the start).
    max_doublings : int
        The feasible start is found by doubling c from max(1, ||F0||_F).

    Returns
    -------
    ScalarLMIResult
        ``c`` strictly feasible, ``lower_bound`` <= c* <= ``c``.

    Raises
    ------
    ValueError
        If F0 is not square or k is not in 1..n.

    Examples
    --------
    >>> import numpy as np
    >>> F0 = np.diag([1.0, 3.0, -2.0])
    >>> r = scalar_lmi_barrier(F0)              # c I - F0 > 0: c* = lambda_max(F0) = 3
    >>> r.status, bool(r.lower_bound <= 3.0 < r.c), bool(r.gap <= 1e-9 * 3)
    ('converged', True, True)
    >>> bool(np.linalg.eigvalsh(r.c * np.eye(3) - F0).min() > 0)
    True
    """
    t0 = clock.now()
    F0 = np.asarray(F0, dtype=float)
    if F0.ndim != 2 or F0.shape[0] != F0.shape[1]:
        raise InvalidMatrixError(f"F0 must be a square matrix, got shape {F0.shape}")
    F0 = (F0 + F0.T) / 2
    n = F0.shape[0]
    k = n if k is None else int(k)
    if not 0 < k <= n:
        raise InputError(f"k must be in 1..{n}, got {k}")
    oracle = _scalar_lmi_oracle(F0, k)

    def result(c, gh, status, steps, reason=None):
        lower = None if c is None else c - gh[0] / gh[1]
        return ScalarLMIResult(None if c is None else float(c), lower, status, steps,
                               clock.now() - t0, reason)

    if k < n and not cholesky_ok(-F0[:n - k, :n - k]):
        return result(None, None, "infeasible", 0, "the block that c does not multiply is not "
                      "negative definite in -F0, so F(c) is not positive definite for any c")
    c0 = max(1.0, float(np.linalg.norm(F0)))
    c, gh = first_feasible_doubling(oracle, c0, max_doublings)
    if gh is None:
        return result(None, None, "infeasible", 0, "F(c) not positive definite up to c = "
                      f"{c0 * 2.0 ** max_doublings:.3g}")
    steps = 0
    while True:
        g, h = gh
        upper, safe = g / h, 1.0 / np.sqrt(h)      # safe <= c - c* <= upper
        if upper <= tol * max(abs(c), 1.0):
            return result(c, gh, "converged", steps)
        if steps >= max_steps:
            return result(c, gh, "max_steps", steps)
        d = 0.99 * upper
        while True:
            steps += 1
            trial = oracle(c - d)
            if trial is not None or d <= safe:
                break
            d = max(np.sqrt(d * safe), 0.999 * safe)   # geometric bisection towards the Dikin step
        if trial is None:     # the Dikin step failed too: F(c) is at its rounding level
            return result(c, gh, "stalled", steps, "the step 1/sqrt(h), feasible in exact "
                          "arithmetic, failed its Cholesky: F(c) is at its rounding level")
        c, gh = c - d, trial
