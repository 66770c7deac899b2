"""The finite-horizon reference: the Riccati differential equation with P(T_f) = 0.

    -dP/dt = Abar^T P + P Abar - P Bbar R^{-1} Bbar^T P + Qbar,   P(T_f) = 0,

gives the exact optimum J_T = 1/2 xbar0^T P_T(0) xbar0 of problem (4) on
[0, T_f] with free end state. Two methods, involving no optimisation:

* ``closed_form``: with P^- the smallest PSD solution and A~ its closed loop,
  Delta = P^- - P_T solves -Delta' = A~^T Delta + Delta A~ + Delta G Delta,
  Delta(T_f) = P^-, whose solution is
  Delta(t) = e^{A~^T s} P^- (I - W(s) P^-)^{-1} e^{A~ s}, s = T_f - t,
  W(s) = int_0^s e^{A~ u} G e^{A~^T u} du (Van Loan), valid although P^- is
  singular;
* ``hamiltonian``: the flow stepped exactly with the Hamiltonian's exponential,
  P <- (E21 + E22 P)(E11 + E12 P)^{-1}, E = e^{M h}, M = [[-Abar, G], [Qbar, Abar^T]],
  from P = 0; it does not use P^-;
* ``radau``: the matrix ODE integrated backward by scipy's Radau with tight
  tolerances (for small N: it carries N(N+1)/2 unknowns).

The closed form subtracts Delta from P^-, so it loses digits where P_T(0) is much
smaller than P^- (short horizons on badly scaled loops); the steps accumulate rounding
along the neutral direction of the flow (P^-'s kernel) on long horizons. :func:`finite_horizon_reference` evaluates both and says
which it trusts.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from .simulation import van_loan_cost
from .settings import DEFAULTS

__all__ = ["riccati_ode_closed_form", "riccati_ode_hamiltonian", "riccati_ode_radau",
           "finite_horizon_value", "finite_horizon_reference", "FiniteHorizonReference"]


def riccati_ode_closed_form(problem, P_minus, s):
    """P_T(T_f - s) for the horizon-to-go s >= 0, from P^- (see module docstring)."""
    G = problem.Bbar @ np.linalg.solve(problem.R, problem.Bbar.T)
    At = problem.Abar - G @ P_minus
    N = problem.N
    if s == 0:
        return np.zeros((N, N))
    PhiT, W = van_loan_cost(At.T, G, s)       # PhiT = e^{A~^T s}, W = int e^{A~ u} G e^{A~^T u}
    Phi = PhiT.T
    D = PhiT @ P_minus @ np.linalg.solve(np.eye(N) - W @ P_minus, Phi)
    P = P_minus - D
    return (P + P.T) / 2


#: Most Hamiltonian steps a reference may take (a stiff loop, e.g. a tiny control weight,
#: would need ~Tf ||M||_1 of them); beyond it the closed form is used unchecked, and said so.
MAX_HAMILTONIAN_STEPS = DEFAULTS.max_hamiltonian_steps


def riccati_ode_hamiltonian(problem, Tf, steps=None, max_steps=MAX_HAMILTONIAN_STEPS):
    """P_T(0) by exact steps of the Hamiltonian flow (no P^-, no discretisation error).

    With M = [[-Abar, G], [Qbar, Abar^T]], G = Bbar R^{-1} Bbar^T, and P = Y X^{-1},
    d/ds [X; Y] = M [X; Y] is the Riccati ODE in the horizon-to-go s. One step of
    length h = Tf / steps maps P to (E21 + E22 P)(E11 + E12 P)^{-1}, E = e^{M h}.
    ``steps`` defaults to ceil(Tf |M|_1), so that |M h|_1 <= 1 and E stays well
    conditioned. Returns (P, steps); (None, steps needed) when that exceeds ``max_steps``.

    Examples
    --------
    A double integrator, checked against the stiff integration of the same ODE:

    >>> import numpy as np
    >>> from types import SimpleNamespace
    >>> pr = SimpleNamespace(Abar=np.array([[0., 1.], [0., 0.]]), Bbar=np.array([[0.], [1.]]),
    ...                      Qbar=np.eye(2), R=np.eye(1), N=2)
    >>> P, n = riccati_ode_hamiltonian(pr, 3.0)
    >>> P_rad, ok = riccati_ode_radau(pr, 3.0)
    >>> bool(ok and np.abs(P - P_rad).max() <= 1e-8 * np.abs(P).max())
    True
    """
    N = problem.N
    if not Tf > 0:
        return np.zeros((N, N)), 0
    G = problem.Bbar @ np.linalg.solve(problem.R, problem.Bbar.T)
    M = np.block([[-problem.Abar, G], [problem.Qbar, problem.Abar.T]])
    n = steps or max(1, int(np.ceil(Tf * np.linalg.norm(M, 1))))
    if n > max_steps:
        return None, n
    E = sla.expm(M * (Tf / n))
    E11, E12, E21, E22 = E[:N, :N], E[:N, N:], E[N:, :N], E[N:, N:]
    P = np.zeros((N, N))
    for _ in range(n):
        P = np.linalg.solve((E11 + E12 @ P).T, (E21 + E22 @ P).T).T
        P = (P + P.T) / 2
    return P, n


def riccati_ode_radau(problem, Tf, rtol=1e-11, atol=1e-12):
    """P_T(0) by integrating the Riccati ODE backward with Radau (reference for small N)."""
    A, Q = problem.Abar, problem.Qbar
    G = problem.Bbar @ np.linalg.solve(problem.R, problem.Bbar.T)
    N = problem.N
    iu = np.triu_indices(N)

    def f(_, y):
        P = np.zeros((N, N))
        P[iu] = y
        P = P + P.T - np.diag(np.diag(P))
        dP = A.T @ P + P @ A - P @ G @ P + Q
        return dP[iu]

    from scipy.integrate import solve_ivp   # a test reference only: not at import
    sol = solve_ivp(f, (0.0, Tf), np.zeros(len(iu[0])), method="Radau", rtol=rtol, atol=atol)
    P = np.zeros((N, N))
    P[iu] = sol.y[:, -1]
    P = P + P.T - np.diag(np.diag(P))
    return P, sol.success


@dataclass
class FiniteHorizonReference:
    """J_T = 1/2 xbar0^T P_T(0) xbar0 by two methods, and the one trusted.

    Attributes
    ----------
    cost : float
        The trusted value.
    method : str
        "closed_form" or "hamiltonian".
    closed_form, hamiltonian, hamiltonian_double : float
        J_T from the closed form, and from the Hamiltonian steps with n and 2n steps.
    steps : int
        n (the steps that would be needed when ``note`` says they were not run).
    spread : float
        |closed_form - hamiltonian| / cost: how far the two methods are apart (NaN if the
        steps failed: the closed form is then used unchecked).
    uncertainty : float
        Relative error bound used for the trusted value: the spread if the closed form
        is trusted (the steps confirm it that far), else the steps' own n-vs-2n spread.
    """

    cost: float
    method: str
    closed_form: float
    hamiltonian: float
    hamiltonian_double: float
    steps: int
    spread: float
    uncertainty: float
    note: str = None


def finite_horizon_reference(problem, P_minus, xbar0, Tf):
    """J_T by the closed form and by the Hamiltonian steps, with the trusted one chosen.

    The Hamiltonian steps are run with n and 2n steps; their difference measures
    their own rounding. The closed form is used unless it lies farther from the
    steps than 10 times that (and 1e-10 relative), in which case it is the outlier
    (the cancellation in P^- - Delta) and the n-step value is used.
    """
    try:
        c = 0.5 * float(xbar0 @ riccati_ode_closed_form(problem, P_minus, Tf) @ xbar0)
    except np.linalg.LinAlgError:   # I - W P^- singular: a loop with growing modes
        c = np.nan
    try:
        P1, n = riccati_ode_hamiltonian(problem, Tf)
        if P1 is None:
            return FiniteHorizonReference(
                c, "closed_form", c, None, None, n, np.nan, np.nan,
                f"Hamiltonian steps not run: {n} needed, more than the cap "
                f"{MAX_HAMILTONIAN_STEPS}; the closed form is unchecked")
        h1 = 0.5 * float(xbar0 @ P1 @ xbar0)
        h2 = 0.5 * float(xbar0 @ riccati_ode_hamiltonian(problem, Tf, 2 * n)[0] @ xbar0) if n else h1
    except np.linalg.LinAlgError:    # a step's E11 + E12 P singular: no second value
        h1 = h2 = np.nan
        n = 0
    if not np.isfinite(c) and np.isfinite(h1) and np.isfinite(h2):
        scale = max(abs(h1), 1e-300)
        return FiniteHorizonReference(h1, "hamiltonian", c, h1, h2, n, np.nan,
                                      abs(h1 - h2) / scale,
                                      "the closed form failed (I - W P^- singular)")
    if not (np.isfinite(h1) and np.isfinite(h2)):
        return FiniteHorizonReference(c, "closed_form", c, h1, h2, n, np.nan, np.nan)
    scale = max(abs(c), abs(h1), 1e-300)
    own = abs(h1 - h2)
    use_h = abs(c - h1) > max(10 * own, 1e-10 * scale)
    spread = abs(c - h1) / scale
    return FiniteHorizonReference(h1 if use_h else c, "hamiltonian" if use_h else "closed_form",
                                  c, h1, h2, n, spread, own / scale if use_h else spread)


def finite_horizon_value(problem, P_minus, xbar0, Tf):
    """J_T = 1/2 xbar0^T P_T(0) xbar0, the trusted value of :func:`finite_horizon_reference`."""
    return finite_horizon_reference(problem, P_minus, xbar0, Tf).cost
