"""The one-variable LMIs of the chi ladder: the Schur condition (15) and the fixed-T condition (14).

Ladder of conditions on chi (each is sufficient for Theorem 2; each removes
one relaxation of the previous one):

1. ``lmi_schur``: the Schur-complement condition (15) with the lambda_2
   relaxation, [[W, -X], [-X^T, 2 chi lambda_2 I - Phi]] > 0, W = I,
   X = Lambda~ + T~ K. Its minimal chi equals the bound (16)
   (:func:`lmi.closed_form.closed_form_schur`).
2. ``lmi_fixed_T``: the exact Lyapunov condition for the paper's T,
   Phi - 2 chi (L_1 (x) I) < 0 (eq. 14), posed after eliminating the
   consensus subspace 1_m (x) R^{n+m} on which L_1 (x) I vanishes; closed form:
   a generalised eigenvalue problem (:func:`lmi.closed_form.closed_form_fixed_T`).
3. the co-designs of :mod:`lmi.ladder.codesign`.

Each is posed in a scaled variable c, O(1) whatever the scale of chi, and solved by the
solver its structure calls for (:mod:`lmi.interior.solvers`): by default the interior point in one
variable, or CVXOPT, Clarabel or SCS through cvxpy. Every result is verified independently
of the solver (:func:`lmi.proofs.certificate.certify`).
"""


import numpy as np

from ocp import clock
from ocp.linalg import norm_2, symmetric_part as _sym
from ocp.observer import effective_gain

from ..proofs.certificate import ConsensusLMI, certify_inflated, power_of_two
from ..closed_form import consensus_reduction
from ..rung import RungResult, RungStatus
from ..interior.scalar_barrier import scalar_lmi_barrier
from ..interior.solvers import MARGIN, OPTIMAL, SCALAR_LMI_SOLVERS, resolve_solver, solve_cvxpy

__all__ = ["lmi_schur", "lmi_fixed_T"]


def _solve_scalar(F0, k, solver):
    """Minimal c with c E - F0 > MARGIN-shifted, E = blkdiag(0, I_k), by ``solver``.

    ``F0`` already carries the margin (F(c) = c E - F0 must be positive definite).
    Returns (status, c, info); status is cvxpy's "optimal" when solved (for the barrier:
    when its bracket on the optimum closed to its tolerance).
    """
    if solver == "barrier":
        r = scalar_lmi_barrier(F0, k)
        info = {"barrier_steps": r.steps, "barrier_bracket_relative":
                None if r.c is None else float(r.gap / max(abs(r.c), 1.0))}
        if r.status == "converged":
            return OPTIMAL, r.c, info
        return f"barrier {r.status}" + (f" ({r.reason})" if r.reason else ""), None, info
    import cvxpy as cp
    n = F0.shape[0]
    c_var = cp.Variable()
    E = np.zeros((n, n))
    E[n - k:, n - k:] = np.eye(k)
    F = c_var * E - F0
    prob = cp.Problem(cp.Minimize(c_var), [(F + F.T) / 2 >> 0])
    st = solve_cvxpy(prob, solver)
    return st, None if c_var.value is None else float(c_var.value), {}


def _rung(key, problem, design, solver, F0, k, factor, build, sign, t0):
    """Solve the scaled LMI, map c to chi = factor c, and certify it (:class:`lmi.rung.RungResult`)."""
    st, c_val, info = _solve_scalar(F0, k, solver)
    T_list = [design.T] * problem.m
    if st != OPTIMAL or c_val is None:
        return RungResult(key, None, None, False, clock.now() - t0, f"solver status {st}",
                          solver=solver, status=RungStatus.FAILED, T_list=T_list,
                          solver_status=str(st))
    c, ok, why, checks = certify_inflated(problem, design, key, c_val * factor, None, build,
                                          sign)
    checks.update(info)
    return RungResult(key, c, effective_gain(c, T_list), ok, clock.now() - t0, why,
                      solver=solver, status=RungStatus.OPTIMUM, T_list=T_list, checks=checks,
                      solver_status=str(st))


def lmi_schur(problem, design, solver="auto"):
    """Minimal chi of the Schur-complement condition (15), W = I (keeps the lambda_2 relaxation).

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
        The paper's observer.
    solver : str
        One of :data:`lmi.interior.solvers.SCALAR_LMI_SOLVERS` ("auto": by structure).

    Returns
    -------
    lmi.rung.RungResult
        The rung ``lmi_schur``, certified or with the reason it is not.
    """
    t0 = clock.now()
    solver = resolve_solver(solver, SCALAR_LMI_SOLVERS)
    N, m = problem.N, problem.m
    X = design.Lambda_tilde + design.T_tilde @ design.K_coupling
    s = max(norm_2(design.Phi), norm_2(X) ** 2, 1.0)   # data scale
    # [[I, -X], [-X^T, 2 chi l2 I - Phi]] block-scaled: rows of X scaled by 1/sqrt(s); the
    # variable is c = 2 l2 chi / s, O(1) whatever the scale of chi
    Xs = X / np.sqrt(s)
    Ps = _sym(design.Phi) / s
    l2 = design.lambda2
    F0 = np.block([[-np.eye(N), Xs], [Xs.T, Ps]]) + MARGIN * np.eye(N + m * N)

    def build(c):
        # congruence by blkdiag(I, sigma I), sigma a power of two near (2 c l2)^-1/2: exact in
        # floating point, so this is the LMI's own matrix with its entries O(1) (unscaled, its
        # norm ~ 2 c l2 buries the margin when chi is large)
        sg = power_of_two((2 * c * l2) ** -0.5) if c > 0 else 1.0
        s2 = sg * sg
        return np.block([[np.eye(N), -sg * X],
                         [-sg * X.T, s2 * (2 * c * l2) * np.eye(m * N) - s2 * design.Phi]])

    return _rung("lmi_schur", problem, design, solver, F0, m * N, s / (2 * l2), build, +1, t0)


def lmi_fixed_T(problem, design, solver="auto"):
    """Minimal chi with Phi - 2 chi (L_1 (x) I) < 0 for the paper's T, consensus part eliminated.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
        The paper's observer.
    solver : str
        One of :data:`lmi.interior.solvers.SCALAR_LMI_SOLVERS` ("auto": by structure).

    Returns
    -------
    lmi.rung.RungResult
        The rung ``lmi_fixed_T``, certified or with the reason it is not.
    """
    t0 = clock.now()
    solver = resolve_solver(solver, SCALAR_LMI_SOLVERS)
    N = problem.N
    # eliminate the consensus subspace exactly: Phi_cc < 0 is fixed (= -I/m), so the
    # condition is the Schur complement 2 chi D - S > 0, scaled by D^{-1/2} on both sides
    St = consensus_reduction(design.Phi, design.L1, N).S_scaled
    s = max(norm_2(St), 1.0)
    # the variable is c = 2 chi / s, O(1) whatever the scale of chi
    k = St.shape[0]
    return _rung("lmi_fixed_T", problem, design, solver, St / s + MARGIN * np.eye(k), k, s / 2,
                 lambda c: ConsensusLMI(design.Phi, design.L1, N, c), -1, t0)
