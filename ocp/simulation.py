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

from .errors import InputError
from .settings import DEFAULTS

__all__ = ["Trajectory", "simulate_linear", "van_loan_cost", "van_loan_doublings",
           "simulate_centralized", "centralized_cost_weight", "settle_time", "Endpoint",
           "exact_endpoint", "centralized_endpoint"]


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


def van_loan_doublings(Acl, dt):
    """k = ceil(log2(||Acl||_1 dt)) (0 if that is <= 1): :func:`van_loan_cost` takes its block
    exponential on dt / 2^k and doubles back k times."""
    nrm = np.linalg.norm(Acl, 1) * dt
    return max(0, int(np.ceil(np.log2(nrm))) if nrm > 1 else 0)


def van_loan_cost(Acl, M, dt):
    """Phi = expm(Acl dt) and G = int_0^dt expm(Acl^T s) M expm(Acl s) ds (Van Loan 1978).

    The block exponential [[-Acl^T, M], [0, Acl]] grows like exp(||Acl|| dt), so
    it is taken on dt / 2^k with ||Acl|| dt / 2^k <= 1 (:func:`van_loan_doublings`) and
    doubled back: G(2h) = G(h) + Phi(h)^T G(h) Phi(h), Phi(2h) = Phi(h)^2.
    """
    N = Acl.shape[0]
    k = van_loan_doublings(Acl, dt)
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


_TINY = np.finfo(float).tiny


class _EvaluationCap(Exception):
    pass


def simulate_linear(Acl, x0, t_final, M=None, n_points=401, method="expm", rtol=1e-10, atol=1e-12):
    """Simulate xdot = Acl x from x0 on [0, t_final], accumulating 1/2 int x^T M x.

    ``method="expm"`` steps the balanced loop by its exponential on a uniform grid, exact
    up to rounding; ``"eig"`` is the modal
    solution; ``"radau"`` uses scipy's implicit Radau IIA integrator with the analytic
    Jacobian (``atol`` in units of max|x0| for the state, of max|x0|^2 max|M| for the
    cost), capped at ``RADAU_EVALUATIONS_PER_STATE`` right-hand-side evaluations per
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
        # the balanced loop, stepped: each step's exponential takes fewer squarings than one
        # over the whole horizon, and the squarings amplify rounding by the non-normality
        Ab, Mb, d = _balanced(Acl, M)
        Phi, G = van_loan_cost(Ab, Mb, t[1] - t[0])
        Y = np.empty((n_points, N))
        c = np.zeros(n_points)
        Y[0] = x0 / d
        for k in range(1, n_points):
            Y[k] = Phi @ Y[k - 1]
            c[k] = c[k - 1] + 0.5 * Y[k - 1] @ G @ Y[k - 1]
        return Trajectory(t, Y * d[None, :], c, "expm")
    if method == "radau":
        cap, count = max(RADAU_EVALUATIONS_PER_STATE * N, RADAU_MIN_EVALUATIONS), [0]
        # atol in the state's units (|x0|) and the cost's (|x0|^2 max|M|): an absolute atol
        # below the rounding of a state that settles at a non-zero pattern leaves Radau's
        # Newton increments at rounding noise, its convergence test fails there, and its
        # steps collapse for the rest of the horizon
        scale = float(np.abs(x0).max())
        atol = np.r_[np.full(N, atol * max(scale, _TINY)),
                     atol * max(scale ** 2 * float(np.abs(M).max()), _TINY)]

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

        # imported here: only this cross-check integrates (scipy.integrate costs every
        # process that imports the workbench a noticeable start-up)
        from scipy.integrate import solve_ivp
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


@dataclass(frozen=True)
class Endpoint:
    """x(T) and the cost 1/2 int_0^T x^T M x dt of xdot = Acl x from x(0), by one block
    exponential applied in ``steps`` equal steps.

    ``products`` counts the matrix products of order 2N it took (one block exponential, then
    two products per doubling) and ``steps`` the matrix-vector steps, counts fixed by
    ||Acl|| T alone; ``status`` "ok" or why not.
    """

    x: np.ndarray
    cost: float
    t_final: float
    products: int
    steps: int = 1
    method: str = "expm (Van Loan, balanced, scaling and squaring, in steps)"
    status: str = "ok"


def _balanced(Acl, M):
    """D^{-1} Acl D and D M D with D the diagonal of powers of two of LAPACK's gebal (no
    permutation), and D's diagonal: the similarity is exact in floating point, and a closed
    loop with large feedback gains has a norm far above its eigenvalues, which the
    exponential's squaring phase would amplify. x = D y for the balanced state y."""
    _, (d, _) = sla.matrix_balance(Acl, permute=False, separate=True)
    Ab = Acl * (1.0 / d)[:, None] * d[None, :]
    Mb = np.asarray(M, dtype=float) * d[:, None] * d[None, :]
    return Ab, Mb, d


def exact_endpoint(Acl, x0, t_final, M):
    """The :class:`Endpoint` of xdot = Acl x at ``t_final`` by Van Loan's block exponential
    (:func:`van_loan_cost`): x(T) and cost = 1/2 x0^T G x0 accumulated over 2^j equal steps.

    Acl is first balanced, D^{-1} Acl D with D diagonal of powers of two (LAPACK's gebal,
    no permutation: the similarity is exact in floating point), and the exponential taken of
    the balanced matrix with the weight D M D: a closed loop with large feedback gains has a
    norm far above its eigenvalues, and the squaring phase would amplify its rounding by that
    ratio. For the same reason the horizon's k = ceil(log2(||D^-1 Acl D||_1 T)) doublings are
    shared: the exponential of the step T / 2^j, j = ceil(k / 2), takes the other floor(k / 2),
    and 2^j matrix-vector steps carry the state. On a non-normal loop the squarings amplify
    rounding along the worst direction, a step only along the state's own.

    Independent of the modal solution (no eigenvectors) and deterministic: its work is one
    Pade exponential of order 2N, 2 floor(k / 2) products and 2^j steps, whatever the
    rounding or the thread count.

    Examples
    --------
    >>> import numpy as np
    >>> A = np.array([[-1.0, 0.0], [0.0, -2.0]])
    >>> e = exact_endpoint(A, np.ones(2), 3.0, np.eye(2))
    >>> exact = 0.5 * ((1 - np.exp(-6)) / 2 + (1 - np.exp(-12)) / 4)
    >>> bool(abs(e.cost - exact) <= 1e-14 * exact), bool(np.allclose(e.x, np.exp([-3, -6])))
    (True, True)
    """
    Acl = np.asarray(Acl, dtype=float)
    x0 = np.asarray(x0, dtype=float)
    Ab = _balanced(Acl, np.zeros_like(Acl))[0]
    steps = 2 ** ((van_loan_doublings(Ab, t_final) + 1) // 2)
    # the stepping of simulate_linear's "expm", on the grid of 2^j steps
    tr = simulate_linear(Acl, x0, t_final, M, n_points=steps + 1, method="expm")
    x, cost = tr.x[-1], float(tr.cost[-1])
    ok = bool(np.all(np.isfinite(x)) and np.isfinite(cost))
    return Endpoint(x, cost, float(t_final), 1 + 2 * van_loan_doublings(Ab, tr.t[1]), steps,
                    status="ok" if ok else "failed: non-finite exponential")


def centralized_endpoint(problem, P, xbar0, t_final):
    """:func:`exact_endpoint` of the centralized closed loop (19) with the weight of its cost."""
    At = problem.Abar - problem.Bbar @ np.linalg.solve(problem.R, problem.Bbar.T @ P)
    return exact_endpoint(At, xbar0, t_final, centralized_cost_weight(problem, P))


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
