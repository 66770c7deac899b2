"""The one damped-Newton path-following driver of the barrier methods, and their shared steps.

A barrier problem (:class:`BarrierObjective`) minimises t c(x) + phi_0(x) over the interior
of its feasible set for increasing t (Boyd & Vandenberghe, Convex Optimization, Sec. 11.3):
:func:`centre` takes damped Newton steps with Armijo backtracking at one t,
:func:`follow_central_path` multiplies t by mu after each centring until the duality-gap
bound nu / t is below ``tol`` times the objective. Both co-design barriers
(:mod:`lmi.codesign_barrier`) run through it, with the same budget and stall rules.
"""

import time
from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg as sla

__all__ = ["BarrierObjective", "Centring", "newton_step", "centre", "follow_central_path",
           "first_feasible_doubling", "cholesky_ok"]

#: A centring ends when half the squared Newton decrement is below this.
DECREMENT_TOL = 1e-9
#: The gap bound nu / t holds near the central path only: Newton decrement at most this.
NEAR_PATH_DECREMENT = 0.25
#: Armijo fraction of the predicted decrease, and the smallest step tried.
ARMIJO = 0.25
SMALLEST_STEP = 1e-12


class BarrierObjective(Protocol):
    """What :func:`centre` needs of a barrier problem; ``x`` is the problem's own point type."""

    def phi(self, x, t):
        """The barrier objective at ``x``; inf outside the strictly feasible set."""

    def newton_system(self, x, t):
        """(gradient, Hessian) of the objective at ``x`` in the problem's coordinates."""

    def direction(self, dx):
        """The Newton step ``dx`` (a vector) as a direction in the point type."""

    def moved(self, x, d, step):
        """x + step d."""

    def objective(self, x):
        """c(x), the quantity minimised (chi)."""


def newton_step(H, g):
    """-H^{-1} g by Cholesky of the Jacobi-scaled H, D^-1/2 H D^-1/2 with D = diag(H).

    The scaling changes the direction by nothing in exact arithmetic, and it takes out the
    disparity of the variables' scales (chi against the entries of T), which late on the
    path makes the unscaled H numerically indefinite. Where the scaled H is still
    indefinite, the least-squares (minimum-norm) solution in the scaled variables with
    singular values below eps * dim * max cut off, as numpy's lstsq does, from the symmetric
    eigendecomposition (H is symmetric, so its singular values are |eigenvalues|).
    """
    d = np.sqrt(np.abs(np.diag(H)))
    d[d == 0] = 1.0
    Hs = H / d[:, None] / d[None, :]
    gs = g / d
    try:
        return -sla.cho_solve(sla.cho_factor(Hs), gs) / d
    except np.linalg.LinAlgError:
        pass
    return -_truncated_ldl_solve(Hs, gs) / d


def _truncated_ldl_solve(H, g):
    """H^+ g approximately, from H = L D L^T (Bunch-Kaufman, scipy.linalg.ldl) with the pivots
    of D below eps dim max|D| treated as zero."""
    L, D, perm = sla.ldl(H, lower=True)
    n = H.shape[0]
    y = sla.solve_triangular(L[perm], g[perm], lower=True, unit_diagonal=True)
    z = np.zeros(n)
    i = 0
    tol = np.finfo(float).eps * n * np.abs(D).max()
    while i < n:
        if i + 1 < n and D[i + 1, i] != 0.0:          # a 2 x 2 pivot
            B = D[i:i + 2, i:i + 2]
            w, V = np.linalg.eigh(B)
            keep = np.abs(w) > tol
            z[i:i + 2] = V[:, keep] @ ((V[:, keep].T @ y[i:i + 2]) / w[keep])
            i += 2
        else:
            z[i] = y[i] / D[i, i] if abs(D[i, i]) > tol else 0.0
            i += 1
    x = np.empty(n)
    x[perm] = sla.solve_triangular(L[perm].T, z, lower=False, unit_diagonal=True)
    return x


def cholesky_ok(X):
    """True when a Cholesky factorisation of X succeeds (X numerically positive definite)."""
    try:
        np.linalg.cholesky(X)
        return True
    except np.linalg.LinAlgError:
        return False


def first_feasible_doubling(test, start, max_doublings):
    """(x, test(x)) for the first x = start 2^k, k = 0..max_doublings, where ``test`` returns
    something other than None or False; (None, None) if there is none."""
    x = start
    for k in range(max_doublings + 1):
        out = test(x)
        if out is not None and out is not False:
            return x, out
        if k < max_doublings:
            x = x * 2.0
    return None, None


@dataclass(frozen=True)
class Centring:
    """The outcome of :func:`centre`: the point, its Newton decrement, the steps taken, whether
    the line search stalled at working precision, whether the deadline cut it short, and the
    seconds of its last step (the cost estimate of the next)."""

    x: object
    decrement: float
    steps: int
    stalled: bool
    cut: bool
    last_step_seconds: float


def centre(problem, x, t, max_steps, deadline=None, last_step_seconds=0.0):
    """Damped Newton on ``problem.phi(., t)`` from ``x``: at most ``max_steps`` steps, and none
    begun that would end past ``deadline`` (a ``time.perf_counter`` value; a step's cost is
    estimated by the last one's, the first by ``last_step_seconds``)."""
    dec, steps, last = np.inf, 0, last_step_seconds
    while steps < max_steps:
        t_step = time.perf_counter()
        if deadline is not None and t_step + last > deadline:
            return Centring(x, dec, steps, False, True, last)
        g, H = problem.newton_system(x, t)
        dx = newton_step(H, g)
        dec = float(-g @ dx)
        steps += 1
        if dec / 2 <= DECREMENT_TOL:
            break
        f0, step, d = problem.phi(x, t), 1.0, problem.direction(dx)
        while step > SMALLEST_STEP:
            x_new = problem.moved(x, d, step)
            f1 = problem.phi(x_new, t)
            if f1 <= f0 - ARMIJO * step * dec:
                break
            step *= 0.5
        if step <= SMALLEST_STEP or f0 - f1 <= 1e-15 * max(1.0, abs(f0)):
            return Centring(x, dec, steps, True, False, last)    # no progress at working precision
        x = x_new
        last = time.perf_counter() - t_step
    return Centring(x, dec, steps, False, False, last)


def follow_central_path(problem, x, t, nu, *, mu=50.0, tol=1e-7, max_newton=600, deadline=None,
                        first_step_seconds=0.0):
    """Centre at t, t mu, t mu^2, ... until nu / t <= tol max(c(x), 1e-6 c(x_start)).

    ``nu`` is the barrier parameter (the gap bound is nu / t near the central path). Returns
    (x, status, info) with status "converged" (the last centring ended near the path, so
    c(x) is within nu / t of the optimum), "stalled" (the gap bound was reached with a
    Newton decrement above :data:`NEAR_PATH_DECREMENT`: x is feasible, its optimality is
    not proven), "max_newton" or "time budget" (a strictly feasible iterate, not an
    optimum). ``info`` holds the counts, the last decrement, the gap bound and the path's
    trace [(t, c(x), Newton steps so far, decrement)].
    """
    c_start = problem.objective(x)
    newton = outer = stalls = 0
    status, dec, trace, last = "max_newton", np.inf, [], first_step_seconds
    while newton < max_newton:
        if deadline is not None and time.perf_counter() > deadline:
            status = "time budget"
            break
        c = centre(problem, x, t, max_newton - newton, deadline, last)
        x, dec, last = c.x, c.decrement, c.last_step_seconds
        newton, outer, stalls = newton + c.steps, outer + 1, stalls + c.stalled
        trace.append((t, problem.objective(x), newton, dec))
        if c.cut:
            status = "time budget"
            break
        # relative gap; absolute against the start when the optimum is ~0 (Hurwitz at chi = 0)
        if nu / t <= tol * max(problem.objective(x), 1e-6 * c_start):
            status = "converged" if dec <= NEAR_PATH_DECREMENT else "stalled"
            break
        t *= mu
    info = {"stalled_centrings": stalls, "final_newton_decrement": float(dec),
            "newton_steps": newton, "outer_iterations": outer, "gap_bound": nu / t,
            "trace": trace}
    return x, status, info
