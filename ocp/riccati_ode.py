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
* ``radau``: the matrix ODE integrated backward by scipy's Radau with tight
  tolerances (for small N: it carries N(N+1)/2 unknowns).
"""

import numpy as np
from scipy.integrate import solve_ivp

from .simulation import van_loan_cost

__all__ = ["riccati_ode_closed_form", "riccati_ode_radau", "finite_horizon_value"]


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

    sol = solve_ivp(f, (0.0, Tf), np.zeros(len(iu[0])), method="Radau", rtol=rtol, atol=atol)
    P = np.zeros((N, N))
    P[iu] = sol.y[:, -1]
    P = P + P.T - np.diag(np.diag(P))
    return P, sol.success


def finite_horizon_value(problem, P_minus, xbar0, Tf):
    """J_T = 1/2 xbar0^T P_T(0) xbar0 by the closed form."""
    P0 = riccati_ode_closed_form(problem, P_minus, Tf)
    return 0.5 * float(xbar0 @ P0 @ xbar0)
