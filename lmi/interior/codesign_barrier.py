"""Structure-exploiting barrier methods for the co-design LMIs of the chi ladder.

The co-design SDP of :func:`lmi.ladder.codesign.codesign` has few variables (one symmetric
T_j per leader and chi) and one large LMI. Clarabel works on the KKT system of
the svec'd cone, a dense block of dimension m(n+m)(m(n+m)+1)/2 (6328 on
paper_3x3), factorised every iteration. A barrier method needs only the Newton
system in the variables, whose Hessian

    H[u, v] = tr(Z A(u) Z A(v)),   Z = (-M(x) - eps I)^{-1},

is assembled here block by block from Kronecker products of N x N blocks of
G Z G^T, G Z and Z (:mod:`lmi.interior.svec`), where
M(x) = sum_j (E_j^T T_j G_j + G_j^T T_j E_j) - chi c L~,
G_j = (Abar - F_j C_j) E_j + E_j K, E_j the j-th block-row selector, L~ = L_1 (x) I.

The method (Boyd & Vandenberghe, Convex Optimization, Sec. 11.3; :mod:`lmi.interior.newton`):
minimise t chi - logdet(-M - eps I) - sum_g logdet(T_g - I) - log chi - sum_g log(tau - tr T_g)
by damped Newton steps, t <- mu t, until the duality-gap bound nu / t is below ``tol``
times chi (the trace bound tau keeps the homogeneous feasible set bounded; a last
centring that stalls is reported, since the gap bound then does not hold).
It starts from the paper's own T (scaled to T >= I), which is strictly feasible
whenever the fixed-T LMI is. With a common T the Lyapunov matrix may carry the
consensus term 1 1^T (x) Y (``consensus_term``): Y is one more variable whose blocks
are the per-pair blocks summed over both leaders, with barriers for T + m Y > 0 and
tr(T + m Y) <= tau. Where the full per-leader Newton system does not fit,
:func:`codesign_scaled_barrier` solves the co-design restricted to T_j = s_j T.
The solver's word is not trusted: every result is certified by
:func:`lmi.proofs.certificate.certify` like every other rung.
"""

import math

import numpy as np
from scipy.linalg.lapack import dpotrf as _potrf, dpotri as _potri
from threadpoolctl import threadpool_limits

from ocp import clock
from ocp.errors import InputError, NumericalFailure
from ocp.linalg import norm_2, symmetric_part
from ocp.observer import consensus_basis, leader_consensus_basis, leader_error_dynamics
from ocp.settings import DEFAULTS

from .newton import (TIME_BUDGET, WORK_BUDGET, PathBudget, cholesky_ok, first_feasible_doubling,
                     follow_central_path)
from .primal_dual import primal_dual_path
from .svec import svec_gather, svec_indices, svec_pairs, sym_kron_index, sym_kron_svec

__all__ = ["METHODS", "codesign_barrier", "codesign_scaled_barrier", "codesign_data",
           "codesign_scale", "BarrierError", "BarrierTooLarge", "NoFeasibleStart",
           "BarrierProblem", "ScaledBarrierProblem", "newton_size", "newton_fits", "newton_flops",
           "scaled_newton_flops",
           "per_leader_misfit"]


class BarrierError(NumericalFailure):
    """The barrier method has no strictly feasible start, or the problem is too large for it."""


class NoFeasibleStart(BarrierError):
    """No strictly feasible start was found for the barrier (the paper's T, scaled, with
    Y = 0 and a power of two chi)."""


class BarrierTooLarge(BarrierError):
    """The co-design's Newton system or its Kronecker workspace exceeds the limits;
    ``variables`` and ``workspace_bytes`` say by how much."""

    def __init__(self, message, variables, workspace_bytes):
        super().__init__(message)
        self.variables, self.workspace_bytes = variables, workspace_bytes


#: Largest Kronecker workspace (m^2 N^4 doubles, twice) and Newton system accepted.
MAX_HESSIAN_BYTES = DEFAULTS.barrier_max_hessian_bytes
MAX_NEWTON_DIM = DEFAULTS.barrier_max_newton_dim
#: Fewest Newton systems the budget left must afford (at :func:`newton_flops` each) for the
#: barrier to begin.
MIN_AFFORDABLE_STEPS = DEFAULTS.barrier_min_affordable_steps
#: A feasible start is looked for at chi = 2^k, k = 0..MAX_DOUBLINGS.
MAX_DOUBLINGS = 99
#: Where the strided search misses, the powers of two tried above the least one feasible in
#: L_1's eigenbasis (the original basis's rounding window, if any, starts there).
NEAR_DOUBLINGS = 3


def barrier_workspace_bytes(m, N, per_leader):
    """The Kronecker workspace of the barrier's Hessian, in bytes: per leader all m^2
    Kronecker pairs at once, for a common T their sum as one GEMM (N^4), twice."""
    return 2 * 8.0 * (m * m * N ** 4 if per_leader else 2 * N ** 4)


def newton_size(m, N, per_leader, use_y=False):
    """(variables, Kronecker workspace bytes) of the barrier's full Newton system: chi, one
    symmetric N x N T per group (each leader, or one common T) and Y with the consensus
    term."""
    p = N * (N + 1) // 2
    return (1 + (m if per_leader else 1) * p + (p if use_y else 0),
            barrier_workspace_bytes(m, N, per_leader))


def newton_flops(m, N, per_leader, use_y=False):
    """Estimated floating-point operations of one Newton system of :class:`BarrierProblem`: the
    slack's inverse and the products by G of order n = m N (about 14 n^3), the Kronecker
    pairs of N x N blocks (at most 4 m^2 N^4) and the Cholesky factor of its
    :func:`newton_size` variables (d^3 / 3). The work budgets count these, so that a path
    stops at the same step on every machine.

    Parameters
    ----------
    m, N : int
        Leaders, and the order n + m of each leader's block.
    per_leader : bool
        One T_j per leader (else a common T).
    use_y : bool
        With the consensus term 1 1^T (x) Y.

    Returns
    -------
    float
        The estimate.

    Examples
    --------
    >>> newton_flops(2, 3, True) == 14 * 6**3 + 4 * 4 * 3**4 + 13**3 / 3
    True
    """
    n, d = m * N, newton_size(m, N, per_leader, use_y)[0]
    return 14.0 * n ** 3 + 4.0 * m * m * N ** 4 + d ** 3 / 3.0


def scaled_newton_flops(m, N):
    """Estimated floating-point operations of one Newton system of
    :class:`ScaledBarrierProblem`: a Cholesky factor, its inverse, two changes of basis and
    two products, all of order n = m N (about 15 n^3).

    Parameters
    ----------
    m, N : int
        Leaders, and the order n + m of each leader's block.

    Returns
    -------
    float
        The estimate.
    """
    return 15.0 * (m * N) ** 3


def newton_fits(m, N, per_leader, use_y=False):
    """Whether the full Newton system fits :data:`MAX_HESSIAN_BYTES` and
    :data:`MAX_NEWTON_DIM` (else the barrier raises :class:`BarrierTooLarge`)."""
    nv, work = newton_size(m, N, per_leader, use_y)
    return work <= MAX_HESSIAN_BYTES and nv <= MAX_NEWTON_DIM


def per_leader_misfit(variables, workspace_bytes):
    """The reason the full per-leader Newton system is not solved (:func:`newton_size`)."""
    return (f"the full per-leader Newton system ({variables} variables, "
            f"{workspace_bytes / 1e9:.1f} GB of Kronecker workspace) does not fit")


def codesign_scale(problem, design):
    """s = max(||K||, max_j ||Abar - F_j C_j||, 1): the co-design LMIs are posed divided by s."""
    Acl = leader_error_dynamics(problem, design)
    return max(norm_2(design.K_coupling), max(norm_2(A) for A in Acl), 1.0)


def codesign_data(problem, design):
    """(G, Lt, s) of the co-design LMI in the scaled units of :func:`lmi.ladder.codesign.codesign`:
    G's block-row j is G_j = (Abar - F_j C_j) E_j + E_j K, over s; Lt = (2 / s) L_1 (x) I."""
    N, m = problem.N, problem.m
    Acl = leader_error_dynamics(problem, design)
    Kc = design.K_coupling
    s = codesign_scale(problem, design)
    G = np.vstack([Kc[j * N:(j + 1) * N] for j in range(m)])
    for j in range(m):
        G[j * N:(j + 1) * N, j * N:(j + 1) * N] += Acl[j]
    return G / s, np.kron(design.L1, np.eye(N)) * (2.0 / s), s


#: The interior-point methods of :func:`codesign_barrier`.
METHODS = ("primal_dual", "barrier")
#: Most iterations of the primal-dual method (each one Newton system, two solves).
MAX_PRIMAL_DUAL_ITERATIONS = 100
#: The primal-dual method's relative gap: the certificate inflates chi by at least 1e-6
#: (``DEFAULTS.inflation_ladder``), so a tighter gap buys no tighter certified chi, and the
#: rounding of its Newton solves stalls it near 1e-7 on ill-conditioned co-designs.
PRIMAL_DUAL_TOL = 1e-6


def codesign_barrier(problem, design, per_leader=True, *, consensus_term=None, tol=None, mu=50.0,
                     max_newton=600, margin=1e-7, trace_factor=1e4, budget=None,
                     method="primal_dual"):
    """Minimal chi with T_j >= I and the co-design LMI, by an interior-point method on the
    variables' Newton system.

    ``method`` "primal_dual" (default): the Nesterov-Todd predictor-corrector method of
    :mod:`lmi.interior.primal_dual` from the barrier's start and a constructed strictly feasible dual
    (:meth:`BarrierProblem.dual_start`), at most :data:`MAX_PRIMAL_DUAL_ITERATIONS`
    iterations, to a relative gap ``tol`` (default :data:`PRIMAL_DUAL_TOL`); "barrier": the
    Newton barrier method of :mod:`lmi.interior.newton`, at most ``max_newton`` steps, to ``tol``
    (default 1e-7). Both assemble the same Newton system (:meth:`BarrierProblem.hessian`).

    Same problem, scaling and margin as :func:`lmi.ladder.codesign.codesign`; see the module
    docstring for the method. BLAS runs on one thread: the matrices are small (N x N blocks,
    a Newton system of 1 + m N (N + 1) / 2), and a contended second thread slows such
    Cholesky factorisations down rather than up.

    With the consensus term (common T only) the Lyapunov matrix is P = I (x) T + 1 1^T (x) Y,
    with Y a further symmetric variable, so V = e^T P e is no longer block diagonal. The LMI
    stays linear because P blkdiag(T^{-1}) (L_1 (x) I) = L_1 (x) I + (1 1^T L_1) (x) (Y T^{-1})
    = L_1 (x) I (1^T L_1 = 0); P > 0 iff T > 0 and T + m Y > 0, which gets its own barrier.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
        The paper's observer, whose F_j, C_j and K the co-design keeps.
    per_leader : bool
        One T_j per leader (else a common T).
    consensus_term : bool, optional
        With the term 1 1^T (x) Y (default: on for a common T).
    tol : float, optional
        Stop when the duality-gap bound is below tol * chi.
    mu : float
        The factor on t per centring (barrier method).
    max_newton : int
        Newton steps in all (barrier method).
    margin : float
        Strictness of the LMI, in the scaled units of :func:`lmi.ladder.codesign.codesign`.
    trace_factor : float
        tr(T_g) <= trace_factor * tr(T_0) keeps the homogeneous feasible set bounded.
    budget : lmi.interior.newton.PathBudget, optional
        The Newton systems' estimated flops (:func:`newton_flops`) and the user's opt-in
        deadline.
    method : {"primal_dual", "barrier"}
        The method (above).

    Returns
    -------
    chi : float
        The least chi reached.
    T_list : list of ndarray
        The T_j (one per leader; all equal for a common T).
    status : str
        As :func:`lmi.interior.newton.follow_central_path` says: "converged", "stalled",
        "max_newton", or "work budget" / "time budget" where ``budget`` stopped it.
    info : dict
        The path's record; ``info["Y"]`` is Y.

    Raises
    ------
    BarrierError
        Without a strictly feasible start.
    InputError
        The consensus term per leader, or an unknown ``method``.
    """
    if consensus_term is None:
        consensus_term = not per_leader
    if consensus_term and per_leader:
        raise InputError("consensus_term needs a common T (per leader the LMI would be bilinear)")
    if method not in METHODS:
        raise InputError(f"unknown method {method!r}; choose one of {', '.join(METHODS)}")
    if tol is None:
        tol = PRIMAL_DUAL_TOL if method == "primal_dual" else 1e-7
    with threadpool_limits(limits=1):
        return _barrier(problem, design, per_leader, consensus_term, tol, mu, max_newton, margin,
                        trace_factor, budget, method)


def _barrier(problem, design, per_leader, use_y, tol, mu, max_newton, margin, trace_factor,
             budget=None, method="barrier"):
    """The iteration of :func:`codesign_barrier`."""
    t_start = clock.now()
    budget = budget if budget is not None else PathBudget()
    bp = BarrierProblem(problem, design, per_leader, use_y, margin)
    chi, Ts, Y = bp.feasible_start()
    # the LMI is homogeneous in (T, chi), so its feasible set is unbounded and the barrier
    # has no minimiser; tr(T_g) <= tau bounds it (reported when active at the end)
    bp.tau = trace_factor * float(np.trace(Ts[0]))
    bp.tau_z = bp.tau   # tr(T + m Y) <= tau_z, as loose as the bound on T (Y = 0 at the start)
    x = (chi, Ts, Y)
    not_begun = _unaffordable(bp, budget, f"{bp.nv} variables")
    if not_begun is not None:   # the start is all there is
        status, info = not_begun
    elif method == "primal_dual":
        x, Zs, status, info = primal_dual_path(bp, x, bp.dual_start(x), tol=tol,
                                               max_iterations=MAX_PRIMAL_DUAL_ITERATIONS,
                                               budget=budget)
        info["Z"] = [Z[0] for _, Z in info.pop("dual_points")]
    else:
        t, first_step = bp.initial_t(x)
        budget.spend(bp.newton_flops)
        x, status, info = _path_if_affordable(bp, x, t, first_step, budget,
                                              f"{bp.nv} variables", mu=mu, tol=tol,
                                              max_newton=max_newton)
    # the LMI's dual points, latest last; the barrier's is the LMI slack's inverse, up to
    # scale (none for a path not begun: its start lies far off the central path)
    if "Z" not in info and not info.get("not_begun"):
        info["Z"] = [symmetric_part(np.linalg.inv(bp.slacks(x)[0]))]
    chi, Ts, Y = x
    info.update(trace_bound_slack=bp.trace_slack(Ts, Y), seconds=clock.now() - t_start,
                trace_bound=bp.tau, trace_bound_y=bp.tau_z if use_y else None,
                Y=None if Y is None else (Y + Y.T) / 2)
    T_list = [(T + T.T) / 2 for T in (Ts if per_leader else Ts * bp.m)]
    return float(chi), T_list, status, info


def _unaffordable(bp, budget, what):
    """(status, info) of a path not begun, or None: the work ``budget`` left affords fewer than
    :data:`MIN_AFFORDABLE_STEPS` Newton systems of ``bp.newton_flops`` (``what`` they are).
    The start lies far off the central path, whose first centring raises chi before later
    ones lower it, so fewer steps end at or above it."""
    left = budget.flops_left
    if left is None or left >= MIN_AFFORDABLE_STEPS * bp.newton_flops:
        return None
    return WORK_BUDGET, _not_begun(
        f"{MIN_AFFORDABLE_STEPS} of its Newton systems ({what}, about "
        f"{bp.newton_flops / 1e9:.3g} Gflop each) exceed the {max(left, 0.0) / 1e9:.3g} Gflop "
        "left of [lmi] codesign_gflop, so the barrier was not begun")


def _path_if_affordable(bp, x, t, first_step, budget, what, *, mu, tol, max_newton):
    """:func:`lmi.interior.newton.follow_central_path` from ``x`` at ``t``, unless the user's deadline
    leaves fewer than :data:`MIN_AFFORDABLE_STEPS` steps at ``first_step`` seconds, the
    measured cost of the first Newton system (``what`` it was): then ``x`` itself, with
    status "time budget" and why (the work budget was checked before that system)."""
    left = budget.deadline.left()
    if left is not None and budget.deadline.passed(MIN_AFFORDABLE_STEPS * first_step):
        return x, TIME_BUDGET, _not_begun(
            f"its first Newton system ({what}) took {first_step:.1f} s and "
            f"{max(left, 0.0):.1f} s of the user's [lmi] codesign_seconds were left, fewer "
            f"than {MIN_AFFORDABLE_STEPS} steps' worth, so the barrier was not begun")
    return follow_central_path(bp, x, t, bp.nu, mu=mu, tol=tol, max_newton=max_newton,
                               budget=budget, first_step_seconds=first_step)


def _not_begun(why=None):
    """The path-following record of a barrier that returns its start without a step."""
    info = {"stalled_centrings": 0, "final_newton_decrement": float("inf"), "newton_steps": 0,
            "outer_iterations": 0, "gap_bound": None, "trace": []}
    if why:
        info["not_begun"] = why
    return info


def _shifted_positive(M):
    """(M + z I, z) with z > 0 the smallest shift that leaves M + z I safely positive
    definite (a thousandth of M's scale above its most negative eigenvalue)."""
    w = np.linalg.eigvalsh(M)
    scale = max(np.abs(w).max(), np.finfo(float).tiny)
    z = max(0.0, -w[0]) + 1e-3 * scale
    return M + z * np.eye(M.shape[0]), z


class BarrierProblem:
    """The co-design LMI in barrier form: its data, the barrier objective, its Newton system
    and one centring step; :func:`codesign_barrier` drives it along the central path.

    Variables: chi, then svec(T_g) for each group g (one per leader, or one common T), then
    svec(Y) for the consensus term. The LMI matrix is M(chi, T, Y) = sum_j E_j^T T_j G_j + its
    transpose (+ the Y term) - chi Lt, all in the scaled units of :func:`lmi.ladder.codesign.codesign`;
    the barrier is t chi - logdet(-M - margin I) - sum logdet(T_g - I) - log chi
    - sum log(tau - tr T_g) [- logdet(T + m Y) - log(tau_z - tr(T + m Y))].
    """

    def __init__(self, problem, design, per_leader, use_y, margin):
        N, m = problem.N, problem.m
        self.N, self.m, self.n = N, m, m * N
        self.design, self.per_leader, self.use_y, self.margin = design, per_leader, use_y, margin
        self.problem = problem
        self.groups = m if per_leader else 1
        self.nv, work = newton_size(m, N, per_leader, use_y)
        self.newton_flops = newton_flops(m, N, per_leader, use_y)
        if not newton_fits(m, N, per_leader, use_y):   # before any set-up work
            raise BarrierTooLarge(
                f"too large for the barrier co-design: the Hessian needs {work / 1e9:.1f} GB of "
                f"Kronecker workspace (limit {MAX_HESSIAN_BYTES / 1e9:.0f}) and a Newton system "
                f"of {self.nv} (limit {MAX_NEWTON_DIM}); use fewer states per leader"
                + ("" if not per_leader else " or a common T"),
                self.nv, work)
        self.G, self.Lt, _ = codesign_data(problem, design)    # G_j = block-row j; dM/dchi = -Lt
        self.grp = np.arange(m) if per_leader else np.zeros(m, dtype=int)
        self.iu = np.triu_indices(N)
        self.p = p = self.iu[0].size
        self.flat = svec_indices(N, self.iu)
        self.kron_index = sym_kron_index(N, self.iu) if per_leader else None
        self.pairs = np.triu_indices(m)                  # the leader pairs j <= k
        self.flat_m = svec_indices(N, self.iu, layout="pr,qs") if not per_leader else None
        self.j1, self.j2, self.wdiag = svec_pairs(N, self.iu)
        self.e_trace = self.svec_sum(np.eye(N))          # derivative of tr(T) along svec
        ny = p if use_y else 0                           # Y's svec coordinates come last
        self.sy = slice(1 + self.groups * p, 1 + self.groups * p + ny)
        self.nu = (self.n + self.groups * N + 1 + self.groups
                   + (N + 1 if use_y else 0))                               # barrier parameter
        self.Gsum = self.G.reshape(m, N, self.n).sum(axis=0)                # G_S = sum_j G_j
        self.tau = self.tau_z = None

    def svec_sum(self, X):
        """S^T vec(X): the derivative along each svec coordinate of tr(X^T dT)."""
        x = X.reshape(-1)
        return (x[self.j1] + x[self.j2]) * self.wdiag

    def unsvec(self, v):
        """The symmetric matrix whose svec coordinates (upper triangle) are v."""
        X = np.zeros((self.N, self.N))
        X[self.iu] = v
        return X + np.triu(X, 1).T

    def build_M(self, chi, Ts, Y=None):
        """The LMI matrix M(chi, T, Y) (negative definite where feasible)."""
        N, m, n, G = self.N, self.m, self.n, self.G
        M = np.zeros((n, n))
        for j in range(m):
            TG = Ts[self.grp[j]] @ G[j * N:(j + 1) * N]
            M[j * N:(j + 1) * N] += TG
        if Y is not None:   # (1 1^T (x) Y) G = E_S^T Y G_S, E_S = 1^T (x) I
            M += np.tile(Y @ self.Gsum, (m, 1))
        M = M + M.T - chi * self.Lt
        return M

    def feasible_start(self):
        """The paper's T (eq. 11, the Lyapunov matrix of the summed leader error dynamics, so
        the LMI's consensus block is a negative multiple of I) scaled to lambda_min 1.001, and
        twice the smallest power of two chi that makes the LMI strictly feasible for it."""
        N, n, margin = self.N, self.n, self.margin
        T0 = self.design.T
        lam = np.linalg.eigvalsh(T0)
        T0 = T0 * (1.001 / lam[0])
        Ts = [T0.copy() for _ in range(self.groups)]
        Y = np.zeros((N, N)) if self.use_y else None
        M0 = self.build_M(0.0, Ts)
        Uc = consensus_basis(self.design.L1, N)[0]
        if np.linalg.eigvalsh(Uc.T @ M0 @ Uc).max() >= -margin:
            raise NoFeasibleStart("no strictly feasible start: the paper's T does not make the "
                                  "consensus block negative definite")
        near = []

        def exponents_near():
            near.extend(self._exponents_near_exact_start())
            return near

        chi, _ = first_feasible_doubling(
            lambda c: cholesky_ok(-self.build_M(c, Ts) - margin * np.eye(n)), 1.0, MAX_DOUBLINGS,
            near=exponents_near)
        if chi is None:
            where = (f"; of 2^{near[0]} (the least power of two feasible in L_1's eigenbasis) "
                     f"to 2^{near[-1]}, none is in this basis, whose rounding of chi Lt "
                     "outgrows the consensus block's margin" if near else "")
            raise NoFeasibleStart("no strictly feasible start found for chi up to "
                                  f"{2.0 ** MAX_DOUBLINGS:.1e}{where}")
        return chi * 2.0, Ts, Y

    def _exponents_near_exact_start(self):
        """The exponents k of the NEAR_DOUBLINGS + 1 powers of two from the least one that
        makes the start's LMI strictly feasible posed in L_1's eigenbasis
        (:class:`ScaledBarrierProblem` at uniform s_j: the same LMI, with chi multiplying an
        exact zero on the consensus block, so its feasibility is a ray in chi); where none of
        them passes here, no larger chi does, since the rounding of chi Lt in this basis
        only grows with chi."""
        try:
            chi = ScaledBarrierProblem(self.problem, self.design, self.margin).least_feasible_power()
        except BarrierError:
            return []
        if chi is None:
            return []
        k0 = int(round(math.log2(chi)))
        return list(range(k0, min(k0 + NEAR_DOUBLINGS, MAX_DOUBLINGS) + 1))

    def dual_start(self, x):
        """A strictly feasible dual point (sum_k A_k^T(Z_k) = e_chi, every Z_k > 0) for the
        primal point x: Z_LMI = eps F^{-1} with tr(Z_LMI Lt) = 1/2, the chi bound's dual the
        other half; each T_g - I bound's dual cancels the LMI's part of the T_g component,
        shifted by the trace bound's dual (chosen to make it positive definite), and with Y
        the T + m Y bound's dual cancels the Y component the same way."""
        N, m, g = self.N, self.m, self.groups
        F_inv = symmetric_part(np.linalg.inv(self.slacks(x)[0]))
        X0 = F_inv * (0.5 / np.sum(F_inv * self.Lt))
        GX = (self.G @ X0).reshape(m, N, m, N)
        need = [np.zeros((N, N)) for _ in range(g)]
        for j in range(m):
            P = GX[j, :, j, :]
            need[self.grp[j]] += P + P.T
        tail = []
        if self.use_y:
            P = GX.sum(axis=(0, 2))
            Xy, xz = _shifted_positive((P + P.T) / m)
            need[0] -= (P + P.T) / m
            tail = [Xy, np.array([[xz]])]
        shifted = [_shifted_positive(M) for M in need]
        return ([X0] + [X for X, _ in shifted] + [np.array([[1.0 - np.sum(X0 * self.Lt)]])]
                + [np.array([[z]]) for _, z in shifted] + tail)

    def _slacks(self, Ts, Y):
        slack = [self.tau - np.trace(T) for T in Ts]
        if Y is not None:   # tr(T + m Y) <= tau_z bounds Y (T + m Y > 0 bounds it below)
            slack.append(self.tau_z - np.trace(Ts[0]) - self.m * np.trace(Y))
        return slack

    def trace_slack(self, Ts, Y):
        """The trace bounds' smallest relative slack (near 0: the bound is active)."""
        slacks = [(self.tau - np.trace(T)) / self.tau for T in Ts]
        if self.use_y:
            slacks.append((self.tau_z - np.trace(Ts[0]) - self.m * np.trace(Y)) / self.tau_z)
        return float(min(slacks))

    def objective(self, x):
        """chi, the quantity minimised."""
        return x[0]

    def direction(self, dx):
        """A Newton step (chi, svec(T_g)..., svec(Y)) as (dchi, [dT_g], dY)."""
        p = self.p
        return (dx[0], [self.unsvec(dx[1 + a * p:1 + (a + 1) * p]) for a in range(self.groups)],
                self.unsvec(dx[self.sy]) if self.use_y else None)

    def moved(self, x, d, step):
        """x + step d."""
        chi, Ts, Y = x
        return (chi + step * d[0], [Ts[a] + step * d[1][a] for a in range(self.groups)],
                Y + step * d[2] if self.use_y else None)

    def phi(self, x, t):
        """The barrier objective at x = (chi, [T_g], Y); inf outside the strictly feasible
        set."""
        chi, Ts, Y = x
        if chi <= 0 or min(self._slacks(Ts, Y)) <= 0:
            return np.inf
        logdet = 0.0
        for S in self.slacks(x):
            if S.shape == (1, 1):       # a scalar bound: its log, not that of a square root
                logdet += float(np.log(S[0, 0]))
                continue
            L, info = _potrf(S, lower=1, clean=0, overwrite_a=1)
            if info != 0:
                return np.inf
            logdet += 2 * float(np.log(np.diag(L)).sum())
        return t * chi - logdet

    # The co-design as a conic problem: minimise chi s.t. every slack S_k(x) = h_k + A_k(x)
    # is positive definite, each a symmetric matrix (1 x 1 for a scalar bound). The barrier
    # is -sum_k logdet S_k; the primal-dual method (lmi.interior.primal_dual) uses the same maps.

    def slacks(self, x):
        """S_k(x) in cone order: the LMI's -M - margin I, T_g - I per group, [[chi]],
        [[tau - tr T_g]] per group, then with Y: T + m Y and [[tau_z - tr(T + m Y)]]."""
        chi, Ts, Y = x
        N = self.N
        out = [-self.build_M(chi, Ts, Y) - self.margin * np.eye(self.n)]
        out += [T - np.eye(N) for T in Ts]
        out.append(np.array([[chi]], dtype=float))
        out += [np.array([[s]]) for s in self._slacks(Ts, None)]
        if Y is not None:
            out += [Ts[0] + self.m * Y, np.array([[self._slacks(Ts, Y)[-1]]])]
        return out

    def slack_map(self, d):
        """A_k(d), the linear part of each slack along d = (dchi, [dT_g], dY)."""
        dchi, dTs, dY = d
        out = [-self.build_M(dchi, dTs, dY)]
        out += list(dTs)
        out.append(np.array([[dchi]], dtype=float))
        out += [np.array([[-np.trace(dT)]]) for dT in dTs]
        if dY is not None:
            out += [dTs[0] + self.m * dY,
                    np.array([[-np.trace(dTs[0]) - self.m * np.trace(dY)]])]
        return out

    def adjoint(self, Xs):
        """sum_k A_k^T(X_k): the gradient in x of sum_k tr(X_k A_k(x)) (X_k in cone order)."""
        N, m, g = self.N, self.m, self.groups
        v = np.zeros(self.nv)
        X = Xs[0]
        GX = (self.G @ X).reshape(m, N, m, N)          # block (j, k): G_j X E_k^T
        v[0] = np.trace(X @ self.Lt) + Xs[1 + g][0, 0]
        for j in range(m):
            v[self._sl(self.grp[j])] -= self.svec_sum(2 * GX[j, :, j, :].T)
        for a in range(g):
            sl = self._sl(a)
            v[sl] += self.svec_sum(Xs[1 + a]) - Xs[2 + g + a][0, 0] * self.e_trace
        if self.use_y:
            ab, sy, Xy, xz = self._sl(0), self.sy, Xs[2 + 2 * g], Xs[3 + 2 * g][0, 0]
            v[sy] -= self.svec_sum(2 * GX.sum(axis=(0, 2)).T)   # G_S X E_S^T
            gy = self.svec_sum(Xy) - xz * self.e_trace
            v[ab] += gy
            v[sy] += self.m * gy
        return v

    def _sl(self, a):
        return slice(1 + a * self.p, 1 + (a + 1) * self.p)

    def hessian(self, Ds):
        """sum_k A_k^T(D_k A_k(.) D_k) in the solver's coordinates: the barrier's Hessian for
        D_k = S_k^{-1}, the primal-dual Schur complement for the Nesterov-Todd D_k."""
        g = self.groups
        H = np.zeros((self.nv, self.nv))
        blocks = self._lmi_hessian(H, Ds[0])
        for a in range(g):
            sl = self._sl(a)
            D, d = Ds[1 + a], Ds[2 + g + a][0, 0]
            H[sl, sl] += svec_gather(np.kron(D, D).reshape(1, -1), self.flat).reshape(self.p,
                                                                                       self.p)
            H[sl, sl] += np.outer(self.e_trace, self.e_trace) * d ** 2
        H[0, 0] += Ds[1 + g][0, 0] ** 2
        if self.use_y:
            self._y_hessian(H, blocks, Ds[2 + 2 * g], Ds[3 + 2 * g][0, 0])
        H[1:, 0] = H[0, 1:]
        return (H + H.T) / 2

    def newton_system(self, x, t):
        """Gradient and Hessian of the barrier objective at x = (chi, [T_g], Y)."""
        Zs = [symmetric_part(np.linalg.inv(S)) for S in self.slacks(x)]
        g = -self.adjoint(Zs)
        g[0] += t
        return g, self.hessian(Zs)

    def _lmi_hessian(self, H, Z):
        """The LMI's chi and T blocks of sum A^T(Z A(.) Z)."""
        N, m, p, G, Lt = self.N, self.m, self.p, self.G, self.Lt
        GZ = G @ Z                                   # block (j, k): G_j Z E_k^T
        GZG = GZ @ G.T
        # chi: A(e_chi) = Lt, so tr(Z Lt Z Lt)
        ZL = Z @ Lt
        H[0, 0] += np.sum(ZL * ZL.T)
        ZLZ = ZL @ Z
        Pb = GZ.reshape(m, N, m, N).transpose(0, 2, 1, 3)          # P[j,k] = G_j Z E_k^T
        Qb = GZG.reshape(m, N, m, N).transpose(0, 2, 1, 3)
        Rb = Z.reshape(m, N, m, N).transpose(0, 2, 1, 3)
        GZLZ = (G @ ZLZ).reshape(m, N, m, N)
        for j in range(m):
            # chi cross term: E_j Z Lt Z G_j^T + G_j Z Lt Z E_j^T, times -1 (A(e_chi) = Lt,
            # A(dT_j) = -(E_j^T dT_j G_j + G_j^T dT_j E_j))
            Wj = GZLZ[:, :, j, :][j]
            H[0, self._sl(self.grp[j])] -= self.svec_sum(Wj + Wj.T)
        # H_jk = kron(P_kj^T, P_jk) + kron(R_jk, Q_jk) + kron(Q_jk, R_jk) + kron(P_jk, P_kj^T);
        # on symmetric directions kron(A, B) and kron(B, A) agree (vec(X^T) = vec(X)), so
        # two Kronecker products suffice; all pairs at once, then the svec entries gathered
        PkjT = Pb.transpose(1, 0, 3, 2)
        if self.per_leader:
            # H is symmetric, so block (k, j) is block (j, k) transposed: the pairs j <= k only
            jj, kk = self.pairs
            Hu = 2.0 * (sym_kron_svec(PkjT[jj, kk], Pb[jj, kk], self.kron_index)
                        + sym_kron_svec(Rb[jj, kk], Qb[jj, kk], self.kron_index))
            Hu = Hu.reshape(-1, p, p)
            Hs = np.empty((m, m, p, p))
            Hs[jj, kk] = Hu
            Hs[kk, jj] = Hu.transpose(0, 2, 1)
            H[1:1 + m * p, 1:1 + m * p] += Hs.transpose(0, 2, 1, 3).reshape(m * p, m * p)
        else:
            # sum_jk U_jk[p, r] V_jk[q, s] = (U~^T V~)[(p, r), (q, s)], U~ = [vec U_jk]_jk
            Msum = 2.0 * (PkjT.reshape(m * m, -1).T @ Pb.reshape(m * m, -1)
                          + Rb.reshape(m * m, -1).T @ Qb.reshape(m * m, -1))
            H[1:1 + p, 1:1 + p] += svec_gather(Msum.reshape(1, -1), self.flat_m).reshape(p, p)
        return Pb, Qb, Rb, GZLZ

    def _y_hessian(self, H, blocks, Dy, dz):
        """The consensus term's blocks: Y enters as one variable with the summed selectors
        (E_S, G_S); its blocks are the sums of the per-pair blocks, P_S = sum_jk P_jk, and
        T-Y pairs use P_jS = sum_k P_jk; then the cones T + m Y > 0 (scaling Dy) and
        tr(T + m Y) <= tau_z (scaling dz)."""
        m, p, sy, flat, e_trace = self.m, self.p, self.sy, self.flat, self.e_trace
        Pb, Qb, Rb, GZLZ = blocks
        ab = self._sl(0)
        PjS, PSj = Pb.sum(axis=1), Pb.sum(axis=0)              # G_j Z E_S^T, G_S Z E_j^T
        QjS, RjS = Qb.sum(axis=1), Rb.sum(axis=1)
        PSS, QSS, RSS = PjS.sum(axis=0), QjS.sum(axis=0), RjS.sum(axis=0)
        WS = GZLZ.sum(axis=(0, 2))                              # G_S (Z Lt Z) E_S^T
        H[0, sy] -= self.svec_sum(WS + WS.T)
        KYY = 2.0 * (np.kron(PSS.T, PSS) + np.kron(RSS, QSS))
        H[sy, sy] += svec_gather(KYY.reshape(1, -1), flat).reshape(p, p)
        # cross pairs (T via block j, Y via S): kron(P_Sj^T, P_jS) + kron(R_jS, Q_jS), summed
        KTY = 2.0 * (np.einsum("jpr,jqs->pqrs", PSj.transpose(0, 2, 1), PjS)
                     + np.einsum("jpr,jqs->pqrs", RjS, QjS))
        HTY = svec_gather(KTY.reshape(1, -1), flat).reshape(p, p)
        H[ab, sy] += HTY
        H[sy, ab] += HTY.T
        # A(dT, dY) = dT + m dY for T + m Y, -tr(dT) - m tr(dY) for the trace bound
        kz = (svec_gather(np.kron(Dy, Dy).reshape(1, -1), flat).reshape(p, p)
              + np.outer(e_trace, e_trace) * dz ** 2)
        H[ab, ab] += kz
        H[ab, sy] += m * kz
        H[sy, ab] += m * kz
        H[sy, sy] += m * m * kz

    def initial_t(self, x):
        """The point of the central path closest to the start in the Newton metric, and the
        seconds of its Newton system and solve (the first step's cost estimate)."""
        t0 = clock.now()
        g0, H0 = self.newton_system(x, 0.0)
        h0 = np.linalg.solve(H0, np.r_[1.0, np.zeros(self.nv - 1)])
        return max(-float(h0 @ g0) / float(h0[0]), self.nu / x[0]), clock.now() - t0


class ScaledBarrierProblem:
    """The per-leader co-design restricted to T_j = s_j T_0 in barrier form, x = (chi, s).

    The LMI is F(chi, s) = -sum_j s_j (E_j^T T_0 G_j + G_j^T T_0 E_j) + chi Lt - margin I > 0
    with s_j > sig = 1 / lambda_min(T_0) (s_j T_0 >= I); the barrier
    t chi - logdet F - log chi - sum_j log(s_j - sig). With C = blkdiag(T_0) G, R = C Z,
    Q = R C^T and Z = F^{-1}, the Hessian of -logdet F in the s_j is
    2 tr(R_ji R_ij) + tr(Q_ij Y_ji) + tr(Y_ij Q_ji) (N x N blocks), so a Newton step costs
    one inverse and two products of order m N.
    """

    def __init__(self, problem, design, margin):
        N, m = problem.N, problem.m
        self.N, self.m, self.n, self.margin = N, m, m * N, margin
        self.newton_flops = scaled_newton_flops(m, N)
        G, _, scale = codesign_data(problem, design)
        self.T0 = (design.T + design.T.T) / 2
        lam0 = float(np.linalg.eigvalsh(self.T0)[0])
        if not lam0 > 0:
            raise BarrierError("the paper's T is not positive definite")
        self.sig = 1.0 / lam0                                # s_j T_0 >= I iff s_j >= sig
        self.C = np.vstack([self.T0 @ G[j * N:(j + 1) * N] for j in range(m)])
        self.nu = self.n + m + 1                             # barrier parameter
        # F is posed in the basis V (x) I of L_1's eigenvectors (V orthogonal, its first
        # column 1/sqrt(m) 1): there chi multiplies diag(0, mu) (x) I, exactly zero on the
        # consensus block, whose margin is O(1); in the original basis the rounding of
        # chi Lt, eps chi ||Lt||, outgrows that margin before chi dominates the coupling
        self.V, mu = leader_consensus_basis(design.L1)
        self.Lt_diag = np.repeat(np.r_[0.0, mu] * (2.0 / scale), N)
        self._last_system = None

    def _in_basis(self, M, inverse=False):
        """(V (x) I)^T M (V (x) I), or (V (x) I) M (V (x) I)^T with ``inverse``."""
        m, N, V = self.m, self.N, self.V
        spec = "ia,aPbQ,jb->iPjQ" if inverse else "ia,iPjQ,jb->aPbQ"
        return np.einsum(spec, V, M.reshape(m, N, m, N), V, optimize=True).reshape(self.n, self.n)

    def F(self, chi, sv):
        """The LMI's matrix in the basis V (x) I (see ``__init__``)."""
        SC = self._in_basis(np.repeat(sv, self.N)[:, None] * self.C)
        F = -(SC + SC.T)
        F[np.diag_indices(self.n)] += chi * self.Lt_diag - self.margin
        return F

    def objective(self, x):
        return x[0]

    def direction(self, dx):
        return dx[0], dx[1:]

    def moved(self, x, d, step):
        return x[0] + step * d[0], x[1] + step * d[1]

    def phi(self, x, t):
        chi, sv = x
        if chi <= 0 or np.any(sv <= self.sig):
            return np.inf
        L, info = _potrf(self.F(chi, sv), lower=1, clean=0, overwrite_a=1)
        if info != 0:
            return np.inf
        return (t * chi - 2 * float(np.sum(np.log(np.diag(L)))) - np.log(chi)
                - float(np.sum(np.log(sv - self.sig))))

    def newton_system(self, x, t):
        # the start's system is formed once to measure its cost (codesign_scaled_barrier),
        # then again by the first centring: kept for that one repeat
        key = (float(x[0]), x[1].tobytes(), float(t))
        if self._last_system is not None and self._last_system[0] == key:
            return self._last_system[1]
        out = self._newton_system(x, t)
        self._last_system = (key, out)
        return out

    def _newton_system(self, x, t):
        chi, sv = x
        N, m, n, C = self.N, self.m, self.n, self.C
        # F^{-1} from the Cholesky factor in the basis V (x) I, which is accurate however far
        # apart the O(1) consensus block and the O(chi) rest lie
        L, info = _potrf(self.F(chi, sv), lower=1, clean=1, overwrite_a=1)
        Zi, info2 = _potri(L, lower=1) if info == 0 else (None, info)
        if info != 0 or info2 != 0:
            raise NumericalFailure("scaled co-design barrier: F is not positive definite at "
                                   "the Newton point")
        Zi = np.tril(Zi) + np.tril(Zi, -1).T
        Z = self._in_basis(Zi, inverse=True)
        Z = (Z + Z.T) / 2
        R = C @ Z
        Q = R @ C.T
        R4, Q4, Z4 = (X.reshape(m, N, m, N) for X in (R, Q, Z))
        # the chi terms from Zi, in the basis where Lt is diagonal and zero on the consensus
        # block: there Z's O(1) consensus block drops out exactly, while Z (L_1 (x) I) in the
        # original basis leaves its rounding, eps ||Z||, far above the O(1/chi) terms sought
        ZL = Zi * self.Lt_diag[None, :]
        g = np.empty(m + 1)
        H = np.empty((m + 1, m + 1))
        g[0] = t - float(np.sum(np.diag(ZL))) - 1.0 / chi
        H[0, 0] = float(np.sum(ZL * ZL.T)) + 1.0 / chi ** 2
        d = sv - self.sig
        g[1:] = 2 * np.einsum("iaia->i", R4) - 1.0 / d
        T1 = np.einsum("jaib,ibja->ij", R4, R4)
        T2 = np.einsum("iajb,jbia->ij", Q4, Z4)
        H[1:, 1:] = 2 * T1 + T2 + T2.T + np.diag(1.0 / d ** 2)
        # d^2(-logdet F)/ds_i dchi = -tr(Z A_i Z Lt) = -2 tr((C Z Lt Z)_ii), with
        # Z Lt Z = (V (x) I) Zi Lt Zi (V (x) I)^T formed in that basis
        ZLZ = self._in_basis(ZL @ Zi, inverse=True)
        H[1:, 0] = H[0, 1:] = -2 * np.einsum("iac,cia->i", C.reshape(m, N, n),
                                             ZLZ.reshape(n, m, N))
        return g, (H + H.T) / 2

    def least_feasible_power(self):
        """The smallest power of two chi strictly feasible at s_j = 1.001 sig, or None."""
        sv = np.full(self.m, 1.001 * self.sig)
        chi, _ = first_feasible_doubling(lambda c: bool(np.isfinite(self.phi((c, sv), 0.0))),
                                         1.0, MAX_DOUBLINGS)
        return chi

    def feasible_start(self):
        """s_j = 1.001 sig and twice the smallest power of two chi strictly feasible for it."""
        sv = np.full(self.m, 1.001 * self.sig)
        chi = self.least_feasible_power()
        if chi is None:
            raise NoFeasibleStart("no strictly feasible start found for chi up to "
                                  f"{2.0 ** MAX_DOUBLINGS:.1e}")
        return 2.0 * chi, sv


def codesign_scaled_barrier(problem, design, *, tol=1e-7, mu=50.0, max_newton=400, margin=1e-7,
                            budget=None):
    """The per-leader co-design restricted to T_j = s_j T_0, T_0 the paper's T: minimal chi
    with s_j T_0 >= I and

        sum_j s_j (E_j^T T_0 G_j + G_j^T T_0 E_j) - chi (2 L_1 (x) I) < 0,

    by the same barrier method as :func:`codesign_barrier` (:class:`ScaledBarrierProblem`),
    in m + 1 variables. The restriction keeps the per-leader freedom of scaling each
    leader's Lyapunov block; its feasible points are feasible for the full per-leader
    co-design, so its chi bounds that optimum from above. It is what fits where the full
    Newton system (1 + m N (N + 1) / 2 variables) does not.

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign
        The paper's observer: its T is T_0.
    tol : float
        The duality-gap tolerance of the path.
    mu : float
        The barrier parameter's growth per centring.
    max_newton : int
        Most Newton steps.
    margin : float
        The LMI's strictness margin.
    budget : PathBudget, optional
        The work budget (default: none).

    Returns
    -------
    chi : float
        The least chi found.
    T_list : list of ndarray
        The s_j T_0.
    status : str
        How the path ended.
    info : dict
        The path's record, as :func:`codesign_barrier`'s.

    Raises
    ------
    BarrierError
        Without a strictly feasible start.
    """
    budget = budget if budget is not None else PathBudget()
    with threadpool_limits(limits=1):
        t_start = clock.now()
        sp = ScaledBarrierProblem(problem, design, margin)
        x = sp.feasible_start()
        start = [float(v) for v in x[1]]
        t = sp.nu / x[0]
        what = f"{sp.m + 1} variables, order {sp.n}"
        not_begun = _unaffordable(sp, budget, what)
        if not_begun is not None:
            status, info = not_begun
        else:
            t_step = clock.now()
            sp.newton_system(x, t)     # kept for the first centring, which counts it
            x, status, info = _path_if_affordable(sp, x, t, clock.now() - t_step, budget, what,
                                                  mu=mu, tol=tol, max_newton=max_newton)
        chi, sv = x
        info.update(trace_bound_slack=None, seconds=clock.now() - t_start,
                    scalings=[float(v) for v in sv], start_scalings=start,
                    start_T_list=[v * sp.T0 for v in start],
                    restriction="T_j = s_j T (the paper's T)")
        return float(chi), [float(v) * sp.T0 for v in sv], status, info
