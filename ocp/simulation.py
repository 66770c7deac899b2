"""Simulation of linear closed loops with their accumulated quadratic cost.

Three methods: exact propagation by the matrix exponential with Van Loan's
block exponential for the cost integral ("expm"), modal propagation with the
cost integral in closed form ("eig", eigenvector conditioning checked), and a
stiff implicit integrator (scipy Radau) on the state augmented with the
running cost ("radau").
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
from scipy.integrate import solve_ivp

from .errors import InputError
from .settings import DEFAULTS

__all__ = ["Trajectory", "simulate_linear", "van_loan_cost", "simulate_centralized",
           "centralized_cost_weight", "settle_time"]


@dataclass
class Trajectory:
    """A simulated trajectory.

    Attributes
    ----------
    t : ndarray (k,)
    x : ndarray (k, N)
        State at each time.
    cost : ndarray (k,)
        Accumulated cost 1/2 int_0^t x^T M x ds.
    method : str
    status : str
        "ok" or the integrator's failure message.
    """

    t: np.ndarray
    x: np.ndarray
    cost: np.ndarray
    method: str
    status: str = "ok"


def van_loan_cost(Acl, M, dt):
    """Phi = expm(Acl dt) and G = int_0^dt expm(Acl^T s) M expm(Acl s) ds (Van Loan 1978).

    The block exponential [[-Acl^T, M], [0, Acl]] grows like exp(||Acl|| dt), so
    it is taken on dt / 2^k with ||Acl|| dt / 2^k <= 1 and doubled back:
    G(2h) = G(h) + Phi(h)^T G(h) Phi(h), Phi(2h) = Phi(h)^2.
    """
    N = Acl.shape[0]
    nrm = np.linalg.norm(Acl, 1) * dt
    k = max(0, int(np.ceil(np.log2(nrm))) if nrm > 1 else 0)
    h = dt / 2 ** k
    H = np.zeros((2 * N, 2 * N))
    H[:N, :N] = -Acl.T
    H[:N, N:] = M
    H[N:, N:] = Acl
    E = sla.expm(H * h)
    Phi = E[N:, N:]
    G = Phi.T @ E[:N, N:]
    for _ in range(k):
        G = G + Phi.T @ G @ Phi
        Phi = Phi @ Phi
    return Phi, (G + G.T) / 2


#: The Radau integrator's cap: this many right-hand-side evaluations per state, and at least
#: RADAU_MIN_EVALUATIONS (ocp.settings says what the bundled grids need).
RADAU_EVALUATIONS_PER_STATE = DEFAULTS.radau_evaluations_per_state
RADAU_MIN_EVALUATIONS = DEFAULTS.radau_min_evaluations


class _EvaluationCap(Exception):
    pass


def simulate_linear(Acl, x0, t_final, M=None, n_points=401, method="expm", rtol=1e-10, atol=1e-12):
    """Simulate xdot = Acl x from x0 on [0, t_final], accumulating 1/2 int x^T M x.

    ``method="expm"`` is exact up to rounding (uniform grid); ``"eig"`` is the modal
    solution; ``"radau"`` uses scipy's implicit Radau IIA integrator with the analytic
    Jacobian, capped at ``RADAU_EVALUATIONS_PER_STATE`` right-hand-side evaluations per
    state (at least ``RADAU_MIN_EVALUATIONS``): a run that reaches the cap returns NaN
    states and says so in ``status``.
    """
    Acl = np.asarray(Acl, dtype=float)
    N = Acl.shape[0]
    x0 = np.asarray(x0, dtype=float)
    M = np.zeros((N, N)) if M is None else np.asarray(M, dtype=float)
    if t_final <= 0:
        raise InputError("t_final must be positive")
    t = np.linspace(0.0, t_final, n_points)
    if method == "expm":
        Phi, G = van_loan_cost(Acl, M, t[1] - t[0])
        X = np.empty((n_points, N))
        c = np.zeros(n_points)
        X[0] = x0
        for k in range(1, n_points):
            X[k] = Phi @ X[k - 1]
            c[k] = c[k - 1] + 0.5 * X[k - 1] @ G @ X[k - 1]
        X[-1] = sla.expm(Acl * t_final) @ x0  # one-shot end point, no accumulated rounding
        return Trajectory(t, X, c, "expm")
    if method == "radau":
        cap, count = max(RADAU_EVALUATIONS_PER_STATE * N, RADAU_MIN_EVALUATIONS), [0]

        def f(t_, y):
            count[0] += 1
            if count[0] > cap:
                raise _EvaluationCap(t_)
            x = y[:N]
            return np.concatenate([Acl @ x, [0.5 * x @ M @ x]])

        def jac(_, y):
            J = np.zeros((N + 1, N + 1))
            J[:N, :N] = Acl
            J[N, :N] = M @ y[:N]
            return J

        try:
            sol = solve_ivp(f, (0.0, t_final), np.concatenate([x0, [0.0]]), method="Radau",
                            t_eval=t, jac=jac, rtol=rtol, atol=atol)
        except _EvaluationCap as stop:
            X = np.full((n_points, N), np.nan)
            return Trajectory(t, X, np.full(n_points, np.nan), "radau",
                              f"failed: evaluation cap {cap} reached at t = {float(stop.args[0]):.4g} "
                              f"of {t_final:.4g}")
        status = "ok" if sol.success else f"failed: {sol.message}"
        Y = sol.y.T
        return Trajectory(sol.t, Y[:, :N], Y[:, N], "radau", status)
    if method == "eig":
        return _simulate_modal(Acl, x0, t, M)
    raise InputError(f"unknown simulation method {method!r}; use 'expm', 'eig' or 'radau'")


#: Eigenvector condition number above which modal propagation is refused.
MODAL_COND_LIMIT = DEFAULTS.modal_cond_limit


def _simulate_modal(Acl, x0, t, M):
    """x(t) = V exp(Lambda t) V^{-1} x0 and the cost integral mode by mode.

    Exact up to rounding amplified by cond(V), which is checked; immune to the
    squaring-phase blow-up that expm suffers on very stiff non-normal
    matrices. The cost uses int_0^t exp((conj(l_i) + l_k) s) ds in closed form.
    """
    w, V = np.linalg.eig(Acl)
    condV = np.linalg.cond(V)
    if not np.isfinite(condV) or condV > MODAL_COND_LIMIT:
        tr = simulate_linear(Acl, x0, t[-1], M, n_points=len(t), method="expm")
        tr.status = f"eigenvectors too ill-conditioned (cond {condV:.1e}); used expm"
        return tr
    c = np.linalg.solve(V, x0)
    E = np.exp(np.outer(t, w))                      # (k, N)
    X = ((E * c[None, :]) @ V.T).real
    G = V.conj().T @ M @ V
    s = np.add.outer(w.conj(), w)                   # conj(l_i) + l_k
    cc = np.outer(c.conj(), c) * G
    small = np.abs(s) * max(t[-1], 1e-300) < 1e-8
    cost = np.empty(len(t))
    for k, tk in enumerate(t):
        with np.errstate(over="ignore", invalid="ignore", divide="ignore"):
            f = np.where(small, tk + s * tk ** 2 / 2, np.expm1(s * tk) / np.where(small, 1, s))
        cost[k] = 0.5 * float(np.sum(cc * f).real)
    return Trajectory(t, X, cost, "eig", f"ok (cond V = {condV:.1e})")


def centralized_cost_weight(problem, P):
    """M = Qbar + P Bbar R^{-1} Bbar^T P, so r|v|^2 + x^T Q x = xbar^T M xbar under eq. (6)."""
    PB = P @ problem.Bbar
    M = problem.Qbar + PB @ np.linalg.solve(problem.R, PB.T)
    return (M + M.T) / 2


def simulate_centralized(problem, P, xbar0, t_final, n_points=401, method="expm"):
    """The centralized closed loop (19) with the accumulated cost 1/2 int (r|v|^2 + x^T Q x)."""
    At = problem.Abar - problem.Bbar @ np.linalg.solve(problem.R, problem.Bbar.T @ P)
    return simulate_linear(At, xbar0, t_final, centralized_cost_weight(problem, P),
                           n_points=n_points, method=method)


def settle_time(rate, factor=40.0, cap=2000.0):
    """Simulation horizon for a loop whose slowest decay rate is ``rate``: ``factor / rate``.

    A zero, negative or non-finite rate (a loop that does not settle) gets ``cap``, so
    every horizon is bounded; ``cap = inf`` is for modal propagation, exact at any t.
    """
    if not np.isfinite(rate) or rate <= 0:
        return cap
    return float(min(factor / rate, cap))
