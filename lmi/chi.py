"""The coupling-gain condition of Section 4 as cvxpy LMIs, certified a posteriori.

Ladder of conditions on chi (each is sufficient for Theorem 2; each removes
one relaxation of the previous one):

1. ``lmi_schur``: the Schur-complement condition (15) with the lambda_2
   relaxation, [[W, -X], [-X^T, 2 chi lambda_2 I - Phi]] > 0, W = I,
   X = Lambda~ + T~ K. Its minimal chi equals the bound (16) (closed form).
2. ``lmi_fixed_T``: the exact Lyapunov condition for the paper's T,
   Phi - 2 chi (L_1 (x) I) < 0 (eq. 14), posed after eliminating the
   consensus subspace 1_m (x) R^{n+m} on which L_1 (x) I vanishes; closed form:
   a generalised eigenvalue problem (:func:`closed_form_fixed_T`).
3. ``codesign_common`` / ``codesign_per_leader`` (Clarabel, or the barrier method
   of :mod:`lmi.barrier`): T (or T_j per leader, used
   as chi T_j^{-1} in eq. 10) as decision variables with chi:
   blkdiag(Lambda_j(T_j)) + T_bar K + K^T T_bar - 2 chi (L_1 (x) I) < 0,
   T_j >= I, minimising chi, which then bounds the effective gain
   chi * lambda_max(T_j^{-1}).

Every result is verified independently of the solver (:func:`certify`).
"""

import time
from dataclasses import dataclass, field

import cvxpy as cp
import numpy as np
import scipy.linalg as sla

from lmi.barrier import (BarrierError, BarrierTooLarge, codesign_barrier,
                         codesign_scaled_barrier, scalar_lmi_barrier)
from ocp.linalg import abscissa_with_level
from ocp.linalg import symmetric_part as _sym
from ocp.observer import consensus_basis, error_matrix, leader_error_dynamics
from ocp.settings import DEFAULTS

__all__ = ["ChiResult", "ConsensusLMI", "ConsensusReduction", "consensus_reduction", "Definiteness", "direct_definiteness", "power_of_two",
           "lmi_schur", "lmi_fixed_T", "closed_form_fixed_T", "closed_form_schur",
           "codesign", "certify", "consensus_basis", "lyapunov_certificate",
           "certified_closed_form_fixed_T", "certify_codesign", "scalar_lmi_solver",
           "SCALAR_LMI_SOLVERS"]

#: Relative margin used for strict inequalities (times the data's scale).
MARGIN = DEFAULTS.lmi_margin


@dataclass
class ChiResult:
    """One rung of the chi ladder.

    Attributes
    ----------
    key : str
    chi : float or None
        The (inflated) chi that was certified, or the solver's value if not certified.
    T_list : list of ndarray
        The Lyapunov matrices the observer uses with this chi.
    effective_gain : float
        chi * max_j lambda_max(T_j^{-1}).
    certified : bool
    reason : str
        Why it is (not) certified.
    solver_status : str
    seconds : float
    checks : dict
    solver : str
        The solver that ran ("CVXOPT", "CLARABEL" or "barrier").
    """

    key: str
    chi: object
    T_list: list
    effective_gain: object
    certified: bool
    reason: str
    solver_status: str
    seconds: float
    checks: dict = field(default_factory=dict)
    solver: str = None


def _status_ok(prob):
    return prob.status == cp.OPTIMAL


def closed_form_schur(design):
    """Minimal chi of the Schur LMI = the bound (16): lambda_max(Phi + X^T X) / (2 lambda_2)."""
    X = design.Lambda_tilde + design.T_tilde @ design.K_coupling
    return float(np.linalg.eigvalsh(_sym(design.Phi + X.T @ X)).max() / (2 * design.lambda2))


@dataclass(frozen=True)
class ConsensusReduction:
    """``base`` in the consensus basis [U_c, U_r] of L_1 (x) I_N, its kernel eliminated.

    ``B_cc``, ``B_cr``: the blocks U_c^T base U_c, U_c^T base U_r; ``S`` the Schur
    complement B_rr - B_rc B_cc^{-1} B_cr; ``dh`` = (mu (x) 1_N)^{-1/2}, D = diag(mu) (x) I
    being U_r^T (L_1 (x) I) U_r; ``S_scaled`` = D^{-1/2} S D^{-1/2}. Then
    base - 2 c (L_1 (x) I) < 0 iff B_cc < 0 and 2 c I > S_scaled.
    """

    B_cc: np.ndarray
    B_cr: np.ndarray
    S: np.ndarray
    dh: np.ndarray
    S_scaled: np.ndarray


def consensus_reduction(base, L1, N):
    """:class:`ConsensusReduction` of ``base`` for the coupling L_1 (x) I_N."""
    Uc, Ur, mu = consensus_basis(L1, N)
    Bcc, Bcr, Brr = Uc.T @ base @ Uc, Uc.T @ base @ Ur, Ur.T @ base @ Ur
    S = _sym(Brr - Bcr.T @ np.linalg.solve(Bcc, Bcr))
    dh = np.kron(mu, np.ones(N)) ** -0.5
    return ConsensusReduction(Bcc, Bcr, S, dh, _sym(dh[:, None] * S * dh[None, :]))


def closed_form_fixed_T(design, N):
    """Minimal chi with Phi - 2 chi (L_1 (x) I) < 0 for the paper's T (generalised eigenvalue).

    In the basis [U_c, U_r], L_1 (x) I = blkdiag(0, D), D = diag(mu) (x) I. The
    condition is Phi_cc < 0 and 2 chi D > S := Phi_rr - Phi_rc Phi_cc^{-1} Phi_cr,
    so chi* = lambda_max(D^{-1/2} S D^{-1/2}) / 2. Returns (chi*, lambda_max(Phi_cc)).
    """
    red = consensus_reduction(design.Phi, design.L1, N)
    top = float(np.linalg.eigvalsh(_sym(red.B_cc)).max())
    return float(np.linalg.eigvalsh(red.S_scaled).max() / 2), top


_EPS = np.finfo(float).eps


@dataclass(frozen=True)
class Definiteness:
    """How far one LMI block is from losing its sign, against what rounding could do to it.

    ``margin`` is the extreme eigenvalue with the required sign (> 0: definite), ``norm`` the
    norm of the matrix whose eigenvalues were taken and ``level`` the rounding level in the
    same coordinates: the sign is trusted only when ``margin > level``. ``basis`` says in
    which coordinates the eigenvalues were taken.
    """

    margin: float
    norm: float
    level: float
    dim: int
    basis: str = "original"

    @property
    def relative(self):
        return self.margin / self.norm

    @property
    def decided(self):
        return self.margin > self.level or self.margin < -self.level


def direct_definiteness(M, sign, basis="original"):
    """Extreme eigenvalue of ``M`` against 50 n eps ||M|| (a backward-stable eigvalsh is exact
    for a matrix within about n eps ||M|| of M)."""
    ev = np.linalg.eigvalsh(_sym(M))
    nrm = max(float(np.abs(ev).max()), 1e-300)
    extreme = float(ev.min() if sign > 0 else -ev.max())
    return Definiteness(extreme, nrm, 50 * len(ev) * _EPS * nrm, len(ev), basis)


def power_of_two(x):
    """The power of two nearest to x > 0 (a scaling by it is exact in floating point)."""
    return float(2.0 ** np.round(np.log2(x)))


@dataclass(frozen=True)
class ConsensusLMI:
    """The LMI ``base - 2 c (L_1 (x) I_N) < 0``, decided in the consensus basis.

    With U = [U_c, U_r] (:func:`consensus_basis`), U_c spanning the kernel 1_m (x) R^N of
    the coupling, the congruence U^T (.) U gives ``[[B_cc, B_cr], [B_rc, B_rr - 2 c D]]``,
    D = diag(mu) (x) I. By Sylvester's law of inertia the LMI holds iff B_cc < 0 and
    ``2 c I - D^{-1/2} S D^{-1/2} > 0``, S = B_rr - B_rc B_cc^{-1} B_cr. Both are O(1)
    relative to their own norms, while the matrix itself has norm ~ 2 c mu_max: for
    chi ~ 1e14 its eigenvalues near B_cc (~ 1/m) lie below the rounding level of that
    norm and cannot be decided directly (measured on the 7 x 7 grids). Each level
    bounds the rounding of the terms that formed the reduced matrix; the coupling's
    departure from an exact kernel (|L_1 1|, zero for integer weights) and from an exactly
    diagonal D in the computed basis are added to it.
    The unreduced test is sound too and decides where c is moderate.
    """

    base: np.ndarray
    L1: np.ndarray
    N: int
    c: float

    def definiteness(self, sign=-1):
        """The better (margin over level) of :meth:`reduced` and :meth:`direct`: both are
        sound, and where c is small the reduction's terms (B_rc B_cc^-1 B_cr) can cost it
        more than the direct test's norm does (a path of 6, measured)."""
        if sign != -1:
            raise ValueError("ConsensusLMI states a negative definite condition")
        return max(self.reduced(), self.direct(), key=lambda d: d.margin / d.level)

    def reduced(self):
        """The test in the consensus basis (see the class docstring)."""
        base = _sym(self.base)
        nb = float(np.linalg.norm(base, "fro"))
        red = consensus_reduction(base, self.L1, self.N)
        Bcr, dh = red.B_cr, red.dh
        cc = direct_definiteness(red.B_cc, -1, "consensus block")
        # B_cc is formed from base: its rounding is relative to ||base||, not to ||B_cc||
        cc = Definiteness(cc.margin, cc.norm, 50 * cc.dim * _EPS * nb, cc.dim, cc.basis)
        if not cc.margin > cc.level:
            return cc
        R = 2 * self.c * np.eye(dh.size) - red.S_scaled
        rr = direct_definiteness(R, +1, "consensus complement, scaled by D^-1/2")
        kernel_res = float(np.abs(self.L1 @ np.ones(self.L1.shape[0])).max())
        inv_cc = 1.0 / cc.margin
        terms = (nb + np.linalg.norm(Bcr, "fro") ** 2 * inv_cc) * dh.max() ** 2 + 2 * self.c
        coupling = 2 * self.c * kernel_res * (1 + np.linalg.norm(Bcr, "fro") * inv_cc) \
            * dh.max() ** 2
        # U_r^T (L_1 (x) I) U_r is diag(mu) (x) I only up to the rounding of the computed
        # basis: its off-diagonal part E, times 2 c, is what replacing it by D leaves out
        _, Vr, mu1 = consensus_basis(self.L1, 1)
        E = Vr.T @ self.L1 @ Vr - np.diag(mu1)
        basis = 2 * self.c * float(np.linalg.norm(E, 2)) / float(mu1.min())
        level = max(rr.level, 50 * rr.dim * _EPS * terms + coupling + basis)
        return Definiteness(rr.margin, rr.norm, level, rr.dim, rr.basis)

    def direct(self):
        """The unreduced test of the same matrix (decides when c is moderate)."""
        return direct_definiteness(self.base - 2 * self.c * np.kron(self.L1, np.eye(self.N)), -1)


def _block_definiteness(B, sign):
    return B.definiteness(sign) if hasattr(B, "definiteness") else direct_definiteness(B, sign)


def _hurwitz_check(W, checks):
    """The spectral abscissa of W^(chi), and whether double precision can decide its sign.

    An abscissa within the rounding level of :func:`ocp.linalg.abscissa_with_level` (chi ~
    1e14 on the 7 x 7 grids makes ||W|| ~ 1e17) does not decide stability. Returns
    (abscissa, decided).
    """
    a, level = abscissa_with_level(W)
    checks["error_spectral_abscissa"] = a
    checks["error_abscissa_rounding_level"] = level
    return a, abs(a) > level


def certify(problem, design, key, chi, T_list, lmi_matrix, sign, t_sim=None, rng_seed=0):
    """Independent verification of a chi certificate.

    ``lmi_matrix`` is the LMI's matrix rebuilt in numpy from the returned point: an array,
    a :class:`ConsensusLMI`, or a tuple of them (a block-diagonal LMI, each block judged
    against its own norm); ``sign`` is +1 (must be positive definite) or -1 (negative
    definite). Checks: (1) the extreme eigenvalue of every block has the required sign
    above its rounding level (:class:`Definiteness`); (2) W^(chi) built from the T_j is
    Hurwitz; (3) a simulation of the error system from a seeded random e(0) decays by
    1e-3 over 20 / rate. The LMI is a Lyapunov inequality for W^(chi), so (1) alone
    implies (2): when the eigenvalues of W^(chi) are below the rounding level of its norm
    (:func:`_hurwitz_check`), (2) and (3) cannot be carried out in double precision, the
    certificate rests on (1) and the reason says so; an abscissa decidedly >= 0 rejects.
    """
    checks = {}
    blocks = lmi_matrix if isinstance(lmi_matrix, (tuple, list)) else (lmi_matrix,)
    worst = min((_block_definiteness(B, sign) for B in blocks), key=lambda d: d.margin / d.level)
    rel = worst.relative
    checks["lmi_extreme_eigenvalue_relative"] = float(rel)
    checks["lmi_rounding_level_relative"] = float(worst.level / worst.norm)
    checks["lmi_basis"] = worst.basis
    W = error_matrix(problem, design, chi, T_list)
    a, decided = _hurwitz_check(W, checks)
    level = worst.level / worst.norm
    where = "" if worst.basis == "original" else f" (in the {worst.basis})"
    if worst.margin <= worst.level:   # the sign must stand above the rounding level
        kind = "positive" if sign > 0 else "negative"
        if worst.margin > -worst.level:
            return False, (f"LMI margin {rel:.1e} of its norm ({worst.margin:.2e} of "
                           f"{worst.norm:.2e}){where} is within the rounding level {level:.1e}: "
                           f"{kind} definiteness cannot be decided in double precision"), checks
        return False, f"LMI matrix not {kind} definite at the " \
                      f"returned point{where} (extreme eigenvalue {worst.margin:.2e}, norm " \
                      f"{worst.norm:.2e})", checks
    if decided and a >= 0:
        return False, f"W(chi) not Hurwitz (spectral abscissa {a:.2e})", checks
    if not decided:
        checks["hurwitz"] = "by the LMI's Lyapunov inequality"
        return True, (f"LMI eigenvalues{where} above their rounding level; W(chi)'s spectral "
                      f"abscissa ({a:.1e}) is within its rounding level "
                      f"{checks['error_abscissa_rounding_level']:.1e}, so Hurwitz rests on the "
                      "LMI's Lyapunov inequality and no simulation is run"), checks
    T = t_sim or 20.0 / (-a)
    e0 = np.random.default_rng(rng_seed).normal(size=W.shape[0])
    w, V = np.linalg.eig(W)
    eT = (V @ (np.exp(w * T) * np.linalg.solve(V, e0))).real
    ratio = float(np.linalg.norm(eT) / np.linalg.norm(e0))
    checks["simulated_decay"] = ratio
    checks["simulated_time"] = T
    if not ratio < 1e-3:
        return False, f"simulated error did not decay (ratio {ratio:.2e} after {T:.3g})", checks
    return True, "LMI eigenvalues, Hurwitz W(chi) and a simulation agree", checks


def lyapunov_certificate(problem, design, chi, T_list=None):
    """Certify that W^(chi) is Hurwitz by a full Lyapunov matrix (not the LMIs' structured V).

    Solves W^T P + P W = -I and accepts when P is positive definite above the
    rounding level (50 n eps ||P||) and the equation's relative residual
    ||W^T P + P W + I|| / (2 ||W|| ||P|| + 1) is below 1e-10. This certifies the
    loop at chi for the given T_j; it is no statement about any LMI.
    Returns (ok, checks).
    """
    W = error_matrix(problem, design, chi, T_list)
    n = W.shape[0]
    P = sla.solve_continuous_lyapunov(W.T, -np.eye(n))
    P = _sym(P)
    nP = np.linalg.norm(P, 2)
    res = np.linalg.norm(W.T @ P + P @ W + np.eye(n), 2) / (2 * np.linalg.norm(W, 2) * nP + 1)
    lmin = float(np.linalg.eigvalsh(P).min())
    checks = {"P_min_eigenvalue_relative": lmin / nP, "lyapunov_relative_residual": float(res)}
    ok = bool(lmin > 50 * n * np.finfo(float).eps * nP and res <= 1e-10)
    return ok, checks


INFLATION_LADDER = DEFAULTS.inflation_ladder


def certified_closed_form_fixed_T(problem, design):
    """The closed form of (14) for the paper's T, inflated and certified like an LMI point.

    The matrix Phi - 2 chi (L_1 (x) I) only decreases with chi, so the certified
    chi holds for every larger chi too (a tail for :func:`lmi.chain.lyapunov_chain`).
    Returns a :class:`ChiResult` with key ``closed_form_fixed_T``.
    """
    t0 = time.perf_counter()
    chi_star = closed_form_fixed_T(design, problem.N)[0]
    c, ok, why, checks = _certify_ladder(problem, design, "closed_form_fixed_T", chi_star, None,
                                         lambda c: ConsensusLMI(design.Phi, design.L1,
                                                                problem.N, c), -1)
    return ChiResult("closed_form_fixed_T", c, [design.T] * problem.m,
                     c / np.linalg.eigvalsh(design.T).min(), ok, why, "closed form",
                     time.perf_counter() - t0, checks)


def _certify_ladder(problem, design, key, chi_star, T_list, build, sign):
    """Certify chi*(1 + delta) for the smallest delta of the ladder that passes."""
    last = (False, "not tried", {})
    for delta in INFLATION_LADDER:
        c = chi_star * (1 + delta)
        ok, why, checks = certify(problem, design, key, c, T_list, build(c), sign)
        checks["inflation"] = delta
        last = (ok, why, checks, c)
        if ok:
            return c, ok, why, checks
    return last[3], last[0], last[1], last[2]


#: Clarabel tolerances of the co-design SDPs: the certified chi is the solver's chi inflated
#: by at least 1e-6 (``INFLATION_LADDER``), so a tighter gap only buys iterations
#: (each costs seconds at m(n+m) = 112).
CODESIGN_TOL = DEFAULTS.codesign_tol


#: The names of :func:`scalar_lmi_solver`.
SCALAR_LMI_SOLVERS = ("auto", "barrier", "cvxopt", "clarabel")


def scalar_lmi_solver(name="auto"):
    """The solver for an LMI in one scalar variable with one dense block (Schur, fixed T).

    ``"auto"`` chooses by structure: with one variable the Newton system is 1 x 1, so the
    project's interior point in one variable (:func:`lmi.barrier.scalar_lmi_barrier`:
    one Cholesky of the block per step) is ``"barrier"``. CVXOPT's interior point costs per
    iteration a few SVD-like passes over the block (Nesterov-Todd scaling), and Clarabel
    factorises the KKT system of the svec'd PSD cone, whose dimension is the square of the
    block size (docs/benchmarks.md measures the three). ``"cvxopt"`` and ``"clarabel"``
    force a cvxpy solver.
    """
    if name not in SCALAR_LMI_SOLVERS:
        raise ValueError(f"unknown scalar LMI solver {name!r}; choose one of "
                         f"{', '.join(SCALAR_LMI_SOLVERS)}")
    if name == "clarabel":
        return cp.CLARABEL
    if name == "cvxopt":
        return cp.CVXOPT
    return "barrier"


#: CVXOPT's own gap and feasibility tolerances (1e-7) are kept: the certified chi is the
#: solver's chi inflated by at least 1e-6 (``INFLATION_LADDER``), and 1e-10 makes CVXOPT stop
#: with a singular KKT system on the Schur LMI of paper_3x3.
CVXOPT_OPTIONS = {"max_iters": 100}


def _solve(prob, solver, tol=1e-10):
    kw = {"solver": solver}
    if solver == cp.CLARABEL:
        kw.update(tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=300)
    elif solver == cp.CVXOPT:
        kw.update(CVXOPT_OPTIONS)
    try:
        prob.solve(**kw)
    except cp.error.SolverError as exc:
        return f"solver error: {exc}"
    return prob.status


class _Scaled:
    """chi = factor * c for a solver's value c of the scaled variable (or None)."""

    def __init__(self, c, factor):
        self.c, self.factor = c, factor

    @property
    def value(self):
        return None if self.c is None else float(self.c) * self.factor


def _scalar_barrier(F0, k):
    """(status, c, info) of :func:`lmi.barrier.scalar_lmi_barrier`; status "optimal" when the
    bracket on the optimum closed to its tolerance, as cvxpy says of a solved problem."""
    r = scalar_lmi_barrier(F0, k)
    info = {"barrier_steps": r.steps, "barrier_bracket_relative":
            None if r.c is None else float(r.gap / max(abs(r.c), 1.0))}
    if r.status == "converged":
        return cp.OPTIMAL, r.c, info
    return f"barrier {r.status}" + (f" ({r.reason})" if r.reason else ""), None, info


def lmi_schur(problem, design, solver="auto"):
    """Minimal chi of the Schur-complement condition (15), W = I (keeps the lambda_2 relaxation).

    ``solver``: a cvxpy solver name, or "auto", "barrier", "cvxopt", "clarabel"
    (:func:`scalar_lmi_solver`).
    """
    t0 = time.perf_counter()
    solver = scalar_lmi_solver(solver) if solver in SCALAR_LMI_SOLVERS else solver
    N, m = problem.N, problem.m
    X = design.Lambda_tilde + design.T_tilde @ design.K_coupling
    s = max(np.linalg.norm(design.Phi, 2), np.linalg.norm(X, 2) ** 2, 1.0)   # data scale
    # [[I, -X], [-X^T, 2 chi l2 I - Phi]] / block-scaled: rows of X scaled by 1/sqrt(s); the
    # variable is c = 2 l2 chi / s, O(1) whatever the scale of chi (1e15 on the 7 x 7 grids)
    Xs = X / np.sqrt(s)
    Ps = _sym(design.Phi) / s
    l2 = design.lambda2
    if solver == "barrier":   # blk - margin I = c E - F0, E = blkdiag(0, I_mN)
        F0 = np.block([[-np.eye(N), Xs], [Xs.T, Ps]]) + MARGIN * np.eye(N + m * N)
        st, c_val, info = _scalar_barrier(F0, m * N)
    else:
        c_var = cp.Variable()
        blk = cp.bmat([[np.eye(N), -Xs], [-Xs.T, c_var * np.eye(m * N) - Ps]])
        cons = [_sym_expr(blk) >> MARGIN * np.eye(N + m * N)]
        prob = cp.Problem(cp.Minimize(c_var), cons)
        st, info = _solve(prob, solver), {}
        c_val = c_var.value
    chi = _Scaled(c_val, s / (2 * l2))
    secs = time.perf_counter() - t0
    T_list = [design.T] * m
    if st != cp.OPTIMAL or chi.value is None:
        return ChiResult("lmi_schur", None, T_list, None, False, f"solver status {st}", str(st), secs,
                         solver=solver)

    def build(c):
        # congruence by blkdiag(I, sigma I), sigma a power of two near (2 c l2)^-1/2: exact in
        # floating point, so this is the LMI's own matrix with its entries O(1) (unscaled,
        # its norm ~ 2 c l2 ~ 1e14 buries the margin on the 7 x 7 grids)
        sg = power_of_two((2 * c * l2) ** -0.5) if c > 0 else 1.0
        s2 = sg * sg
        return np.block([[np.eye(N), -sg * X],
                         [-sg * X.T, s2 * (2 * c * l2) * np.eye(m * N) - s2 * design.Phi]])

    c, ok, why, checks = _certify_ladder(problem, design, "lmi_schur", float(chi.value), None,
                                         build, +1)
    checks.update(info)
    return ChiResult("lmi_schur", c, T_list, c / np.linalg.eigvalsh(design.T).min(), ok, why,
                     str(st), time.perf_counter() - t0, checks, solver)


def _sym_expr(E):
    return (E + E.T) / 2


def lmi_fixed_T(problem, design, solver="auto"):
    """Minimal chi with Phi - 2 chi (L_1 (x) I) < 0 for the paper's T, consensus part eliminated.

    ``solver``: a cvxpy solver name, or "auto", "barrier", "cvxopt", "clarabel"
    (:func:`scalar_lmi_solver`).
    """
    t0 = time.perf_counter()
    solver = scalar_lmi_solver(solver) if solver in SCALAR_LMI_SOLVERS else solver
    N, m = problem.N, problem.m
    # eliminate the consensus subspace exactly: Phi_cc < 0 is fixed (= -I/m), so the
    # condition is the Schur complement 2 chi D - S > 0, scaled by D^{-1/2} on both sides
    St = consensus_reduction(design.Phi, design.L1, N).S_scaled
    s = max(np.linalg.norm(St, 2), 1.0)
    # the variable is c = 2 chi / s, O(1) whatever the scale of chi
    k = St.shape[0]
    if solver == "barrier":
        st, c_val, info = _scalar_barrier(St / s + MARGIN * np.eye(k), k)
    else:
        c_var = cp.Variable()
        prob = cp.Problem(cp.Minimize(c_var), [c_var * np.eye(k) - St / s >> MARGIN * np.eye(k)])
        st, info = _solve(prob, solver), {}
        c_val = c_var.value
    chi = _Scaled(c_val, s / 2)
    secs = time.perf_counter() - t0
    T_list = [design.T] * m
    if st != cp.OPTIMAL or chi.value is None:
        return ChiResult("lmi_fixed_T", None, T_list, None, False, f"solver status {st}", str(st), secs,
                         solver=solver)
    build = lambda c: ConsensusLMI(design.Phi, design.L1, N, c)  # noqa: E731
    c, ok, why, checks = _certify_ladder(problem, design, "lmi_fixed_T", float(chi.value), None,
                                         build, -1)
    checks.update(info)
    return ChiResult("lmi_fixed_T", c, T_list, c / np.linalg.eigvalsh(design.T).min(), ok, why,
                     str(st), time.perf_counter() - t0, checks, solver)


def codesign(problem, design, per_leader=True, solver=cp.CLARABEL, consensus_term=None,
             max_seconds=None):
    """Co-design T_j (per leader, or one common T) and chi: minimise chi s.t. T_j >= I and

    blkdiag((Abar - F_j C_j)^T T_j + T_j (Abar - F_j C_j)) + T_bar K + K^T T_bar
    - 2 chi (L_1 (x) I) < 0,

    posed in the original coordinates, where the matrix is sparse in the
    decision variables (a congruence with the dense consensus basis [U_c, U_r]
    is equivalent but made every entry depend on every T_j: 11x slower per
    Clarabel iteration on paper_3x3, measured). With T_j >= I the effective gain
    chi lambda_max(T_j^{-1}) is at most chi. Clarabel runs with gap and
    feasibility tolerances ``CODESIGN_TOL``: the returned chi is inflated and
    certified independently anyway (:func:`certify`). ``solver="barrier"`` solves
    the same SDP (same scaling and margin) with the structure-exploiting Newton
    barrier of :mod:`lmi.barrier` (several times faster than Clarabel here, see
    docs/benchmarks.md); its point is certified the same way.

    With a common T the Lyapunov matrix gets a consensus term,
    P = I (x) T + 1 1^T (x) Y (Y symmetric, T + m Y > 0): the LMI above gains
    (1 1^T (x) Y) W0 + W0^T (1 1^T (x) Y), W0 = blkdiag(Abar - F_j C_j) + K, and stays
    linear because (1 1^T (x) Y) T_bar^{-1} (L_1 (x) I) = 0. Without it V is block
    diagonal and the certified chi was 7.2x the design's own threshold on paper_3x3;
    with it 1.24x (measured). Per leader the same term would make the LMI bilinear.
    ``consensus_term`` (default: on for a common T): when the point with the term is
    not certified, the co-design is repeated without it and the certified one of the
    two is returned; the reason says so. (With the looser trace bound 1e4 tr(T_0) this
    happened on paths with m(n+m) = 102 and 140: the term's optimum lay where the LMI's
    margin is at the rounding level of its norm, measured.)
    """
    if consensus_term is None:
        consensus_term = not per_leader
    deadline = time.perf_counter() + max_seconds if max_seconds else None

    def left():   # the barrier's remaining budget, shared by both solves
        return None if deadline is None else max(deadline - time.perf_counter(), 1e-3)

    if not consensus_term or per_leader:
        return _codesign(problem, design, per_leader, solver, False, left())
    r = _codesign(problem, design, False, solver, True, left())
    if r.certified:
        return r
    r0 = _codesign(problem, design, False, solver, False, left())
    r0.reason += f"; with the consensus term: not certified ({r.reason})"
    r0.seconds += r.seconds
    return r0 if r0.certified else r


def _codesign(problem, design, per_leader, solver, use_y, max_seconds=None):
    """One co-design solve; see :func:`codesign`."""
    t0 = time.perf_counter()
    N, m = problem.N, problem.m
    key = "codesign_per_leader" if per_leader else "codesign_common"
    if solver == "barrier":
        try:
            # with the consensus term a tighter trace bound (slack reported): at 1e4 tr(T_0) the
            # barrier stalled on paths with m(n+m) = 102, 140 where the LMI's margin reached the
            # rounding level of its norm (~1e7); at 1e2 it converges and certifies, and
            # paper_3x3 is unchanged (slack 0.99; measured)
            chi_b, T_list, st, info = codesign_barrier(
                problem, design, per_leader, consensus_term=use_y, margin=MARGIN,
                trace_factor=1e2 if use_y else 1e4, max_seconds=max_seconds)
        except BarrierError as exc:
            if per_leader and isinstance(exc, BarrierTooLarge):
                return _codesign_scaled(problem, design, (
                    f"the full per-leader Newton system ({exc.variables} variables, "
                    f"{exc.workspace_bytes / 1e9:.1f} GB of Kronecker workspace) does not fit"),
                    max_seconds, t0)
            return ChiResult(key, None, None, None, False, str(exc), "not run",
                             time.perf_counter() - t0)
        Y = info.pop("Y", None)
        r = certify_codesign(problem, design, key, chi_b, T_list, f"barrier {st}", t0, info, Y=Y)
        if st in ("max_newton", "time budget"):   # a strictly feasible iterate, not an optimum
            cap = ("its Newton-step cap" if st == "max_newton" else
                   f"its time budget ({max_seconds:.0f} s)")
            r.reason += (f"; the barrier stopped at {cap} after {info['newton_steps']} Newton "
                         "steps: chi is a feasible point, not the co-design optimum")
        if st == "stalled":   # a certified feasible point, not a proven optimum
            r.reason += (f"; barrier stalled (Newton decrement {info['final_newton_decrement']:.1e}"
                         " at the last centring): chi is an upper bound on the co-design optimum")
        return r
    Acl = leader_error_dynamics(problem, design)
    Kc = design.K_coupling
    s = max(np.linalg.norm(Kc, 2), max(np.linalg.norm(A, 2) for A in Acl), 1.0)
    if per_leader:
        Ts = [cp.Variable((N, N), symmetric=True) for _ in range(m)]
    else:
        Tc = cp.Variable((N, N), symmetric=True)
        Ts = [Tc] * m
    chi = cp.Variable()
    Tbar = cp.bmat([[Ts[j] if j == k else np.zeros((N, N)) for k in range(m)] for j in range(m)])
    Lam = cp.bmat([[(Acl[j].T @ Ts[j] + Ts[j] @ Acl[j]) / s if j == k else np.zeros((N, N))
                    for k in range(m)] for j in range(m)])
    TK = Tbar @ (Kc / s)
    expr = Lam + TK + TK.T - (2 / s) * chi * np.kron(design.L1, np.eye(N))
    cons = [chi >= 0]
    Yv = None
    if use_y:   # the consensus term of the Lyapunov matrix, as in lmi.barrier
        Yv = cp.Variable((N, N), symmetric=True)
        Dk = error_matrix(problem, design, 0.0) / s      # W0 = blkdiag(Abar - F_j C_j) + K
        YD = cp.kron(np.ones((m, m)), Yv) @ Dk
        expr = expr + YD + YD.T
        cons.append(Tc + m * Yv >> 0)
    cons.append(_sym_expr(expr) << -MARGIN * np.eye(m * N))
    cons += [T >> np.eye(N) for T in (Ts if per_leader else [Tc])]
    prob = cp.Problem(cp.Minimize(chi), cons)
    st = _solve(prob, solver, tol=CODESIGN_TOL)
    if st != cp.OPTIMAL or chi.value is None:
        return ChiResult(key, None, None, None, False, f"solver status {st}", str(st),
                         time.perf_counter() - t0)
    return certify_codesign(problem, design, key, float(chi.value), [_sym(T.value) for T in Ts],
                             str(st), t0, Y=None if Yv is None else _sym(Yv.value))


def _codesign_scaled(problem, design, why_not_full, max_seconds, t0):
    """The per-leader co-design where its full Newton system does not fit: restricted to
    T_j = s_j T (:func:`lmi.barrier.codesign_scaled_barrier`), then chi re-derived for those
    T_j exactly, as the generalised eigenvalue of the consensus reduction (the barrier's own
    chi rests on Cholesky factors whose margin is at the rounding level of the LMI's norm on
    the 7 x 7 grids: it lay 15 % below the exact minimum there, measured), and certified."""
    key = "codesign_per_leader"
    try:
        chi_b, T_list, st, info = codesign_scaled_barrier(problem, design, margin=MARGIN,
                                                          max_seconds=max_seconds)
    except BarrierError as exc:
        return ChiResult(key, None, None, None, False, f"{why_not_full}; restricted to "
                         f"T_j = s_j T: {exc}", "not run", time.perf_counter() - t0)
    red = consensus_reduction(codesign_base(problem, design, T_list), design.L1, problem.N)
    chi_exact = float(np.linalg.eigvalsh(red.S_scaled).max() / 2)
    info.update(barrier_chi=chi_b, chi_exact_for_its_T=chi_exact)
    r = certify_codesign(problem, design, key, chi_exact, T_list, f"barrier (T_j = s_j T) {st}",
                         t0, info)
    r.reason += (f"; {why_not_full}, so T_j is restricted to s_j T (the paper's T, m + 1 "
                 f"variables; barrier {st} after {info['newton_steps']} Newton steps) and chi "
                 "is the exact minimum for those T_j: a feasible point of the per-leader "
                 "co-design, not its optimum")
    return r


def codesign_base(problem, design, T_list):
    """blkdiag((Abar - F_j C_j)^T T_j + T_j (Abar - F_j C_j)) + T_bar K + K^T T_bar: the
    co-design LMI's matrix at chi = 0 for block-diagonal Lyapunov matrices T_j."""
    Acl = leader_error_dynamics(problem, design)
    Kc = design.K_coupling
    Tb = sla.block_diag(*T_list)
    return (sla.block_diag(*[A.T @ T + T @ A for A, T in zip(Acl, T_list)])
            + Tb @ Kc + Kc.T @ Tb)


def certify_codesign(problem, design, key, chi_value, T_list, status, t0, checks0=None, Y=None):
    """Certify a co-design point (chi, T_j[, Y]) independently of the solver that returned it.

    With the consensus term Y (common T) the Lyapunov matrix is
    P = I (x) T + 1 1^T (x) Y; the blocks checked are P W + W^T P < 0 at chi and P > 0,
    each with the rounding margin of its own norm.
    """
    N, m = problem.N, problem.m
    if Y is not None:
        P = sla.block_diag(*T_list) + np.kron(np.ones((m, m)), Y)
        Dk = error_matrix(problem, design, 0.0)           # W0 = blkdiag(Abar - F_j C_j) + K
        base = P @ Dk + Dk.T @ P
        build = lambda c: (ConsensusLMI(base, design.L1, N, c), -P)  # noqa: E731  (two blocks)
    else:
        base = codesign_base(problem, design, T_list)
        build = lambda c: ConsensusLMI(base, design.L1, N, c)  # noqa: E731
    c, ok, why, checks = _certify_ladder(problem, design, key, chi_value, T_list, build, -1)
    if Y is not None:
        checks["consensus_term_norm_relative"] = float(np.linalg.norm(Y, 2)
                                                       / np.linalg.norm(T_list[0], 2))
    checks.update(checks0 or {})
    tmin = [np.linalg.eigvalsh(T).min() for T in T_list]
    checks["T_min_eigenvalue"] = float(min(tmin))
    if ok and min(tmin) < 1 - 1e-6:
        ok, why = False, f"T_j >= I violated at the returned point (min eigenvalue {min(tmin):.3e})"
    return ChiResult(key, c, T_list, c / min(tmin), ok, why, status, time.perf_counter() - t0,
                     checks)
