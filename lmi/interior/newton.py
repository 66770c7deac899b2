"""The one damped-Newton path-following driver of the barrier methods, and their shared steps.

A barrier problem (:class:`BarrierObjective`) minimises t c(x) + phi_0(x) over the interior
of its feasible set for increasing t (Boyd & Vandenberghe, Convex Optimization, Sec. 11.3):
:func:`centre` takes damped Newton steps with Armijo backtracking at one t,
:func:`follow_central_path` multiplies t by mu after each centring until the duality-gap
bound nu / t is below ``tol`` times the objective. Both co-design barriers
(:mod:`lmi.interior.codesign_barrier`) run through it, with the same budget and stall rules.

A path's budget (:class:`PathBudget`) counts work: the estimated floating-point operations of
its Newton systems (``problem.newton_flops`` each), the same on every machine. A wall-clock
limit (:class:`ocp.clock.Deadline`) applies only where the user set one.
"""

from dataclasses import dataclass
from typing import Protocol

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.clock import Deadline

__all__ = ["BarrierObjective", "Centring", "PathBudget", "WORK_BUDGET", "TIME_BUDGET",
           "step_flops", "newton_step", "centre", "follow_central_path", "first_feasible_doubling",
           "cholesky_ok"]

#: The statuses of a path that its budget stopped: the work one, and the user's wall clock.
WORK_BUDGET, TIME_BUDGET = "work budget", "time budget"


class PathBudget:
    """What the Newton systems of one or more paths may cost: ``flops`` (estimated floating-point
    operations, None for no limit) and the user's opt-in ``deadline`` (an
    :class:`ocp.clock.Deadline`; by default none).

    Examples
    --------
    >>> b = PathBudget(flops=10.0)
    >>> b.stops(4.0), b.spend(4.0), b.stops(4.0), b.spend(4.0), b.stops(4.0)
    (None, None, None, None, 'work budget')
    """

    def __init__(self, flops=None, deadline=None):
        self.flops_left = None if flops is None else float(flops)
        self.flops = self.flops_left
        self.deadline = deadline if deadline is not None else Deadline()

    def stops(self, step_flops, step_seconds=0.0):
        """:data:`WORK_BUDGET` where a step of ``step_flops`` is not affordable,
        :data:`TIME_BUDGET` where the user's deadline would pass within ``step_seconds``, else
        None."""
        if self.flops_left is not None and step_flops > self.flops_left:
            return WORK_BUDGET
        if self.deadline.passed(step_seconds):
            return TIME_BUDGET
        return None

    def spend(self, step_flops):
        """Count one Newton system of ``step_flops``."""
        if self.flops_left is not None:
            self.flops_left -= float(step_flops)

#: A centring ends when half the squared Newton decrement is below this.
DECREMENT_TOL = 1e-9
#: The gap bound nu / t holds near the central path only: Newton decrement at most this.
NEAR_PATH_DECREMENT = 0.25
#: Armijo fraction of the predicted decrease, and the smallest step tried.
ARMIJO = 0.25
SMALLEST_STEP = 1e-12
#: Most Newton steps of one centring: from a centred point the next is a few steps away
#: (mu = 50), so a centring that needs more is crawling at working precision.
MAX_CENTRING_STEPS = 60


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
    """-H^{-1} g by Cholesky; where rounding makes H numerically indefinite near the end of
    the path, the least-squares (minimum-norm) solution with singular values below
    eps * dim * max cut off, as numpy's lstsq does, from the symmetric eigendecomposition
    (H is symmetric, so its singular values are |eigenvalues|: the same solution at a
    third of the cost of an SVD). The caller judges the step by its decrement -g^T dx,
    which is not positive where H's rounding has negative curvature along g
    (:func:`centre` then stops: no descent direction at working precision).
    """
    try:
        return -sla.cho_solve(sla.cho_factor(H), g)
    except np.linalg.LinAlgError:
        pass
    w, V = np.linalg.eigh(H)
    keep = np.abs(w) > np.finfo(float).eps * H.shape[0] * np.abs(w).max()
    return -(V[:, keep] @ ((V[:, keep].T @ g) / w[keep]))


def cholesky_ok(X):
    """True when a Cholesky factorisation of X succeeds (X numerically positive definite);
    False for a matrix with a NaN or infinite entry, which LAPACK may factor silently."""
    if not np.all(np.isfinite(X)):
        return False
    try:
        np.linalg.cholesky(X)
        return True
    except np.linalg.LinAlgError:
        return False


#: Exponents skipped per probe of :func:`first_feasible_doubling`.
DOUBLING_STRIDE = 4


def first_feasible_doubling(test, start, max_doublings, near=None):
    """(x, test(x)) for the first x = start 2^k, k = 0..max_doublings, where ``test`` returns
    something other than None or False; (None, None) if there is none.

    k is probed in strides of :data:`DOUBLING_STRIDE`, and the exponents below the first
    stride that passes are then tried in order: about k / 4 + 3 tests instead of k + 1 (a
    feasible start 2^83 away is 24 Cholesky factorisations, not 84). A definiteness test
    passes on a window of k, not on a ray: in floating point a coupling 2^99 times the data
    buries the block it does not multiply, so the probes are no bisection; where every
    stride misses a window narrower than the stride, every k is tried in order, or, given
    ``near`` (a function returning exponents), only the k it returns: those where a test free
    of that rounding says the window must lie."""
    def passes(k):
        out = test(start * 2.0 ** k)
        return None if out is None or out is False else out

    probes = list(range(0, max_doublings + 1, DOUBLING_STRIDE))
    if probes[-1] != max_doublings:
        probes.append(max_doublings)
    tried = set()
    for i, k in enumerate(probes):
        tried.add(k)
        out = passes(k)
        if out is not None:
            for j in range(probes[i - 1] + 1 if i else k, k):
                tried.add(j)
                o = passes(j)
                if o is not None:
                    return start * 2.0 ** j, o
            return start * 2.0 ** k, out
    for k in (range(max_doublings + 1) if near is None else near()):
        if k not in tried:
            out = passes(k)
            if out is not None:
                return start * 2.0 ** k, out
    return None, None


@dataclass(frozen=True)
class Centring:
    """The outcome of :func:`centre`: the point, its Newton decrement, the steps taken, whether
    the line search stalled at working precision, the budget status that cut it short (None
    where none did), and the seconds of its last step (for the user's opt-in deadline)."""

    x: object
    decrement: float
    steps: int
    stalled: bool
    cut: str
    last_step_seconds: float


def step_flops(problem):
    """The estimated flops of one of ``problem``'s Newton systems (0 where it states none:
    such a problem is bounded by its step counts alone)."""
    return float(getattr(problem, "newton_flops", 0.0))


def centre(problem, x, t, max_steps, budget=None, last_step_seconds=0.0):
    """Damped Newton on ``problem.phi(., t)`` from ``x``: at most ``max_steps`` steps, and none
    begun that ``budget`` (a :class:`PathBudget`) does not afford, each step costing
    ``problem.newton_flops`` (for the user's deadline, the last step's seconds, the first's
    ``last_step_seconds``)."""
    budget = budget if budget is not None else PathBudget()
    dec, steps, last = np.inf, 0, last_step_seconds
    max_steps = min(max_steps, MAX_CENTRING_STEPS)
    flops = step_flops(problem)
    while steps < max_steps:
        t_step = clock.now()
        cut = budget.stops(flops, last)
        if cut:
            return Centring(x, dec, steps, False, cut, last)
        g, H = problem.newton_system(x, t)
        budget.spend(flops)
        dx = newton_step(H, g)
        dec = float(-g @ dx)
        steps += 1
        if dec <= 0:      # no descent direction at working precision
            return Centring(x, dec, steps, True, None, last)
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
            # no progress at working precision: stalled unless already near the path
            return Centring(x, dec, steps, dec > NEAR_PATH_DECREMENT, None, last)
        x = x_new
        last = clock.now() - t_step
    return Centring(x, dec, steps, dec > NEAR_PATH_DECREMENT, None, last)


def follow_central_path(problem, x, t, nu, *, mu=50.0, tol=1e-7, max_newton=600, budget=None,
                        first_step_seconds=0.0):
    """Centre at t, t mu, t mu^2, ... until nu / t <= tol max(c(x), 1e-6 c(x_start)).

    ``nu`` is the barrier parameter (the gap bound is nu / t near the central path). Returns
    (x, status, info) with status "converged" (the last centring ended near the path, so
    c(x) is within nu / t of the optimum), "stalled" (the gap bound was reached with a
    Newton decrement above :data:`NEAR_PATH_DECREMENT`, or a centring stopped without a
    descent direction at working precision: x is feasible, its optimality is not proven
    to ``tol``; two such centrings in a row end the path, as a larger t changes only the
    gradient, not the Hessian whose rounding stopped them), "max_newton",
    :data:`WORK_BUDGET` or :data:`TIME_BUDGET` (``budget``, a :class:`PathBudget`, stopped
    it: a strictly feasible iterate, not an optimum). ``info`` holds the counts, the last
    decrement, the path's trace [(t, c(x), Newton steps so far, decrement)] and
    ``gap_bound``: nu / t at the last
    centring that ended near the path, c(x) there minus it being a lower bound on the
    optimum (None if no centring did).
    """
    budget = budget if budget is not None else PathBudget()
    c_start = problem.objective(x)
    newton = outer = stalls = 0
    stalled_before = False   # the last centring found no descent direction
    status, dec, trace, last, gap = "max_newton", np.inf, [], first_step_seconds, None
    while newton < max_newton:
        c = centre(problem, x, t, max_newton - newton, budget, last)
        x, dec, last = c.x, c.decrement, c.last_step_seconds
        newton, outer = newton + c.steps, outer + 1
        trace.append((t, problem.objective(x), newton, dec))
        if c.cut:
            status = c.cut
            break
        stalls += c.stalled
        no_descent = c.stalled and dec <= 0
        if no_descent and stalled_before:
            status = "stalled"
            break
        stalled_before = no_descent
        near = 0 <= dec <= NEAR_PATH_DECREMENT
        if near:
            gap = nu / t
        # relative gap; absolute against the start when the optimum is ~0 (Hurwitz at chi = 0)
        target = tol * max(problem.objective(x), 1e-6 * c_start)
        if nu / t <= target:
            status = "converged" if near else "stalled"
            break
        t *= mu
    info = {"stalled_centrings": stalls, "final_newton_decrement": float(dec),
            "newton_steps": newton, "outer_iterations": outer, "gap_bound": gap,
            "trace": trace}
    return x, status, info
