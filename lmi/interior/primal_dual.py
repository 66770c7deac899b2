"""A primal-dual interior-point method for LMIs in few variables, on the barrier's own maps.

The problem is the dual-form SDP

    minimise c^T x  subject to  S_k(x) = h_k + A_k(x) > 0  (k = 1..K),

each S_k a symmetric matrix (1 x 1 for a scalar bound), with its dual

    maximise -sum_k tr(h_k Z_k)  subject to  sum_k A_k^T(Z_k) = c,  Z_k >= 0,

and the duality gap c^T x + sum_k tr(h_k Z_k) = sum_k tr(S_k Z_k) for a dual-feasible Z.
Each iteration solves the Nesterov-Todd Newton system (Todd, Toh & Tutuncu, SIAM J. Optim.
8 (1998) 769-796): with D_k the inverse of the NT scaling (D_k S_k D_k = Z_k),

    H dx = sum_k A_k^T(M_k) - c,   H = sum_k A_k^T(D_k A_k(.) D_k),
    dZ_k = M_k - Z_k - D_k A_k(dx) D_k,

with M_k = 0 for the affine (predictor) step and, for the corrector, M_k = R_k [lam_k <>
(sigma mu I - dS~_k o dZ~_k)] R_k^T in the scaled space of :class:`Scaling` (u o v =
(u v + v u) / 2, dS~, dZ~ the affine step there; without the second-order term M_k is
sigma mu S_k^{-1}). mu = sum_k tr(S_k Z_k) / nu, nu = sum_k dim S_k, and sigma is
Mehrotra's (mu_aff / mu)^3 from the affine step, solved with the same factorised H
(Mehrotra, SIAM J. Optim. 2 (1992) 575-601). H has the form of the barrier's Hessian with S_k^{-1}
replaced by D_k, so a problem that assembles its barrier Hessian by structure
(:class:`lmi.interior.codesign_barrier.BarrierProblem`) assembles this one the same way. The primal
iterate stays strictly feasible (its slacks are formed from x and tested); the dual
residual c - sum_k A_k^T(Z_k) shrinks by (1 - alpha_dual) at each step.

A primal-dual method takes tens of iterations where the barrier method takes several
Newton steps per centring (:mod:`lmi.interior.newton`): the same Newton systems, fewer of them.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla

from ocp import clock
from ocp.linalg import symmetric_part

from .newton import PathBudget, cholesky_ok, step_flops

__all__ = ["Scaling", "nt_scaling", "step_to_boundary", "primal_dual_path", "ConicProblem",
           "STEP_FRACTION", "DUAL_RESIDUAL_TOL"]

#: Fraction of the step to the boundary of the cones that is taken.
STEP_FRACTION = 0.95
#: A step shorter than this in both primal and dual is no progress.
SMALLEST_STEP = 1e-10
#: Largest dual residual ||c - sum_k A_k^T(Z_k)|| / ||c|| of a converged point: the residual
#: the rounding of the Newton solves leaves on the ill-conditioned co-designs.
DUAL_RESIDUAL_TOL = 1e-4
#: Iterations in a row whose primal and dual steps are both shorter than :data:`SHORT_STEP`
#: end the method as stalled: the steps have reached the rounding of the Newton solves.
SLOW_ITERATIONS = 4
SHORT_STEP = 0.1
#: Halvings of a primal step whose slacks rounding makes indefinite.
MAX_HALVINGS = 30


class ConicProblem:
    """What :func:`primal_dual_path` needs of a problem (``x`` is its own point type):
    ``slacks(x)`` and ``slack_map(d)`` (lists of symmetric arrays, cone by cone),
    ``adjoint(Xs)`` and ``hessian(Ds)`` (vector and matrix in the solver's coordinates),
    ``direction(dx)``, ``moved(x, d, step)`` and ``objective(x)``, and ``nv`` (the number of
    variables); c is the first coordinate vector (the objective is the first variable)."""


@dataclass(frozen=True)
class Scaling:
    """The Nesterov-Todd scaling of one cone at (S, Z): R with R^T S R = diag(lam) =
    R^{-1} Z R^{-T}, so that D = R R^T satisfies D S D = Z (D is the inverse of the NT
    point W, W Z W = S)."""

    R: np.ndarray
    R_inv: np.ndarray
    lam: np.ndarray
    D: np.ndarray


def nt_scaling(S, Z):
    """:class:`Scaling` from the Cholesky factors S = L_s L_s^T, Z = L_z L_z^T and the SVD
    L_z^T L_s = U diag(lam) V^T: R = L_s^{-T} V diag(lam)^{1/2} (Todd, Toh & Tutuncu,
    Sec. 4)."""
    Ls = np.linalg.cholesky(S)
    Lz = np.linalg.cholesky(Z)
    _, lam, Vt = np.linalg.svd(Lz.T @ Ls)
    rl = np.sqrt(lam)
    R = sla.solve_triangular(Ls, Vt.T, lower=True, trans="T") * rl
    R_inv = (Vt @ Ls.T) / rl[:, None]
    return Scaling(R, R_inv, lam, symmetric_part(R @ R.T))


def step_to_boundary(S, dS):
    """The largest alpha with S + alpha dS positive semidefinite (inf if every alpha is),
    for S positive definite: -1 / lambda_min(L^{-1} dS L^{-T}), S = L L^T."""
    if S.shape == (1, 1):
        r = dS[0, 0] / S[0, 0]
        return -1.0 / r if r < 0 else np.inf
    L = np.linalg.cholesky(S)
    X = sla.solve_triangular(L, dS, lower=True)
    X = sla.solve_triangular(L, X.T, lower=True)
    lo = np.linalg.eigvalsh(symmetric_part(X))[0]
    return -1.0 / lo if lo < 0 else np.inf


@dataclass(frozen=True)
class _Step:
    dx: np.ndarray
    dS: list
    dZ: list
    alpha_primal: float
    alpha_dual: float


def _direction(problem, solve, Ss, Zs, scalings, rhs_matrices):
    """dx from H dx = sum_k A_k^T(M_k) - c and the dual step dZ_k = M_k - Z_k - D_k dS_k D_k,
    with M_k = ``rhs_matrices[k]`` (0 for the affine step)."""
    rhs = problem.adjoint(rhs_matrices) if rhs_matrices is not None else np.zeros(problem.nv)
    rhs[0] -= 1.0
    dx = solve(rhs)
    dS = problem.slack_map(problem.direction(dx))
    M = rhs_matrices or [0.0] * len(Ss)
    dZ = []
    for Mk, Z, sc, dSk in zip(M, Zs, scalings, dS):
        dZ.append(symmetric_part(Mk - Z - sc.D @ dSk @ sc.D))
    ap = min(step_to_boundary(S, d) for S, d in zip(Ss, dS))
    ad = min(step_to_boundary(Z, d) for Z, d in zip(Zs, dZ))
    return _Step(dx, dS, dZ, ap, ad)


def _corrector_matrix(sc, sigma_mu, dS_aff, dZ_aff):
    """M = R [lam <> (sigma mu I - dS~ o dZ~)] R^T, the right-hand side of the corrected
    complementarity (u o v = (u v + v u) / 2, lam <> X the solution Y of lam o Y = X, and
    dS~ = R^T dS R, dZ~ = R^{-1} dZ R^{-T} the affine step in the scaled space)."""
    dSs = sc.R.T @ dS_aff @ sc.R
    dZs = sc.R_inv @ dZ_aff @ sc.R_inv.T
    X = -(dSs @ dZs + dZs @ dSs) / 2
    X[np.diag_indices_from(X)] += sigma_mu
    Y = 2 * X / (sc.lam[:, None] + sc.lam[None, :])
    return symmetric_part(sc.R @ Y @ sc.R.T)


#: Steps of iterative refinement of each Newton solve.
REFINEMENT_STEPS = 2


def _refined(H):
    """A solve of H y = b: Cholesky, or where rounding makes H numerically indefinite,
    Cholesky of H + delta diag(H) (delta from n eps up, times 10 until it factorises); then
    :data:`REFINEMENT_STEPS` steps of iterative refinement against H itself. The Schur
    complement's scaled condition grows like 1 / mu^2, and the dual step inherits the
    solve's error as a dual residual, so the error is driven to the rounding level of H y."""
    n = H.shape[0]
    d = np.abs(np.diag(H))
    delta = 0.0
    while True:
        try:
            c = sla.cho_factor(H + np.diag(delta * d) if delta else H, check_finite=False)
            break
        except np.linalg.LinAlgError:
            delta = n * np.finfo(float).eps if not delta else 10 * delta
            if delta > 1e-2:
                raise

    def solve(b):
        y = sla.cho_solve(c, b, check_finite=False)
        for _ in range(REFINEMENT_STEPS):
            y = y + sla.cho_solve(c, b - H @ y, check_finite=False)
        return y
    return solve


def _gap(Ss, Zs):
    return float(sum(np.sum(S * Z) for S, Z in zip(Ss, Zs)))


def primal_dual_path(problem, x, Zs, *, tol=1e-7, max_iterations=100, budget=None):
    """Mehrotra predictor-corrector NT steps from a strictly feasible x and a positive
    definite dual start Zs until the duality gap sum_k tr(S_k Z_k) is below
    tol max(c(x), 1e-6 c(x_start)).

    Returns (x, Zs, status, info). status: "converged" (the gap is below its target and the
    dual residual r = c - sum_k A_k^T(Z_k) at most :data:`DUAL_RESIDUAL_TOL` of ||c||, so Z is
    dual feasible to that accuracy and c(x) is within the gap of the optimum of the problem
    with c moved by r), "stalled" (the gap reached with a larger residual, steps shorter
    than :data:`SHORT_STEP` in :data:`SLOW_ITERATIONS` iterations in a row, or a scaling or
    Newton system that rounding made impossible), "max_newton"
    (``max_iterations`` reached), "work budget" or "time budget" (``budget``, a
    :class:`lmi.interior.newton.PathBudget`, does not afford the next iteration: one Newton system of
    ``problem.newton_flops``, or the user's deadline within the last iteration's seconds); x
    is strictly feasible in every case. ``info`` holds the
    counts, the trace [(mu, c(x), iteration, ||r||)], ``gap_bound`` (the last gap; None
    unless converged), ``dual_residual`` and ``dual_points``: the dual iterates (gap / c(x),
    Zs) where the relative gap first fell below each power of ten, then the last one, oldest
    first. An earlier iterate lies further inside the dual cones, so its dual feasibility can
    be proven where the last one's sits at the rounding level (:mod:`lmi.proofs.dual_bound`).
    """
    budget = budget if budget is not None else PathBudget()
    flops = step_flops(problem)
    nu = sum(Z.shape[0] for Z in Zs)
    c_start = problem.objective(x)
    status, trace, last, gap_bound, it, resid = "max_newton", [], 0.0, None, 0, np.inf
    Ss = problem.slacks(x)
    slow = 0
    points, decade = [], 0
    while it < max_iterations:
        t_step = clock.now()
        gap = _gap(Ss, Zs)
        r = -problem.adjoint(Zs)
        r[0] += 1.0
        resid = float(np.linalg.norm(r))
        obj = problem.objective(x)
        trace.append((gap / nu, obj, it, resid))
        rel = gap / obj if obj > 0 else np.inf
        if rel < 10.0 ** -decade:
            while rel < 10.0 ** -decade:
                decade += 1
            points.append((rel, Zs))
        if gap <= tol * max(obj, 1e-6 * c_start):
            status = "converged" if resid <= DUAL_RESIDUAL_TOL else "stalled"
            gap_bound = gap if status == "converged" else None
            break
        cut = budget.stops(flops, last)
        if cut:
            status = cut
            break
        step = _iterate(problem, Ss, Zs, gap / nu)
        budget.spend(flops)
        if step is None:
            status = "stalled"
            break
        x, Ss, Zs, taken = _take(problem, x, Zs, step)
        it += 1
        last = clock.now() - t_step
        slow = slow + 1 if max(taken) < SHORT_STEP else 0
        if max(taken) <= SMALLEST_STEP or slow >= SLOW_ITERATIONS:
            status = "stalled"
            break
    info = {"stalled_centrings": int(status == "stalled"), "final_newton_decrement": None,
            "newton_steps": it, "outer_iterations": it, "gap_bound": gap_bound,
            "dual_residual": resid, "trace": trace,
            "dual_points": points + ([(_relative_gap(problem, x, Ss, Zs), Zs)]
                                     if not points or points[-1][1] is not Zs else []),
            "method": "primal-dual (Nesterov-Todd, Mehrotra predictor-corrector)"}
    return x, Zs, status, info


def _relative_gap(problem, x, Ss, Zs):
    obj = problem.objective(x)
    return _gap(Ss, Zs) / obj if obj > 0 else np.inf


def _iterate(problem, Ss, Zs, mu):
    """The predictor-corrector direction at (Ss, Zs), or None where a scaling fails."""
    try:
        scalings = [nt_scaling(S, Z) for S, Z in zip(Ss, Zs)]
    except np.linalg.LinAlgError:
        return None
    try:
        solve = _refined(problem.hessian([sc.D for sc in scalings]))
    except np.linalg.LinAlgError:
        return None
    aff = _direction(problem, solve, Ss, Zs, scalings, None)
    ap, ad = min(1.0, aff.alpha_primal), min(1.0, aff.alpha_dual)
    nu = sum(Z.shape[0] for Z in Zs)
    mu_aff = _gap([S + ap * d for S, d in zip(Ss, aff.dS)],
                  [Z + ad * d for Z, d in zip(Zs, aff.dZ)]) / nu
    sigma = min(1.0, max(mu_aff / mu, 0.0) ** 3)
    M = [_corrector_matrix(sc, sigma * mu, dS, dZ)
         for sc, dS, dZ in zip(scalings, aff.dS, aff.dZ)]
    return _direction(problem, solve, Ss, Zs, scalings, M)


def _take(problem, x, Zs, step):
    """The damped step: primal and dual lengths apart, each STEP_FRACTION of the way to its
    boundary (at most 1); the primal one halved while rounding leaves a slack indefinite.
    Returns (x, slacks, Zs, (primal, dual) lengths taken)."""
    ap = min(1.0, STEP_FRACTION * step.alpha_primal)
    ad = min(1.0, STEP_FRACTION * step.alpha_dual)
    d = problem.direction(step.dx)
    for _ in range(MAX_HALVINGS):
        x_new = problem.moved(x, d, ap)
        Ss = problem.slacks(x_new)
        if all(cholesky_ok(S) for S in Ss):
            break
        ap *= 0.5
    else:
        return x, problem.slacks(x), Zs, (0.0, 0.0)
    Zs_new = [Z + ad * dZ for Z, dZ in zip(Zs, step.dZ)]
    if not all(cholesky_ok(Z) for Z in Zs_new):
        Zs_new = Zs
        ad = 0.0
    return x_new, Ss, Zs_new, (ap, ad)
