"""Finite-horizon CasADi transcriptions of problem (4) on [0, T_f] (free end state).

The problem is kept apart from its transcription (rockit style)::

    fh = FiniteHorizonOCP(problem, xbar0, Tf)
    res = fh.solve(MultipleShooting(intervals=400), solver="hpipm")

``solver`` is a CasADi QP plugin (``hpipm``, ``qpoases``, ``osqp``, ``proxqp``, ``daqp``),
an NLP plugin (``ipopt``, ``fatrop``), ``kkt-qr`` (CasADi's sparse QR on the KKT system)
or ``riccati`` (the KKT system factorised by the backward Riccati recursion in numpy).

Both transcriptions are linear-quadratic, so each is assembled numerically
as a sparse QP in the stage order HPIPM expects, [u_0, x_1, u_1, x_2, ...],
with xbar(0) eliminated (it enters the first gap as a constant). Every
returned point is checked against the transcribed dynamics here, whatever
the solver says: a point violating them is a failed row, never a number.
"""

import time
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
from scipy.linalg.lapack import dpotrf as _potrf, dpotrs as _potrs

from .errors import InputError, NumericalFailure
from .simulation import van_loan_cost
from .settings import DEFAULTS

__all__ = ["FiniteHorizonOCP", "MultipleShooting", "Collocation", "FiniteHorizonResult",
           "equidistributed_grid",
           "QP_SOLVERS", "NLP_SOLVERS", "available_solvers", "clear_conic_cache"]

QP_SOLVERS = ("hpipm", "qpoases", "osqp", "proxqp", "daqp")
NLP_SOLVERS = ("ipopt", "fatrop")
#: Direct solves of the equality-constrained QP's KKT system [[H, A^T], [A, 0]] with a CasADi
#: sparse linear solver (``casadi.Linsol``): exact in one factorisation, no iterations.
KKT_SOLVERS = ("kkt-qr",)
#: The same KKT system factorised stage by stage by the backward discrete Riccati recursion
#: (the factorisation HPIPM runs inside its iterations), here in numpy: exact, O(K (N+m)^3)
#: time, O(K N^2) memory, no CasADi set-up. Not a CasADi plugin; verified like every solver.
RECURSION_SOLVERS = ("riccati",)
ALL_SOLVERS = QP_SOLVERS + NLP_SOLVERS + KKT_SOLVERS + RECURSION_SOLVERS

#: Relative violation of the transcribed dynamics above which a point is rejected.
DYNAMICS_TOL = DEFAULTS.dynamics_tol
#: Relative KKT stationarity residual |Hw + g + A'lam| above which a point is rejected.
STATIONARITY_TOL = DEFAULTS.stationarity_tol


def available_solvers():
    """Solvers whose CasADi plugin loads on this machine, and the numpy recursion (always)."""
    out = [s for s in QP_SOLVERS if ca.has_conic(s)]
    out += [s for s in NLP_SOLVERS if ca.has_nlpsol(s)]
    out += [s for s in KKT_SOLVERS if ca.has_linsol(s.split("-", 1)[1])]
    return out + list(RECURSION_SOLVERS)


@dataclass(frozen=True)
class MultipleShooting:
    """Direct multiple shooting with exact zero-order hold (Van Loan) on ``intervals`` steps.

    The only approximation is the piecewise-constant v; the dynamics and the
    stage cost are integrated exactly on every interval. ``grid`` (optional) is
    a tuple of ``intervals + 1`` increasing breakpoints from 0 to 1, as
    fractions of T_f; the default is the uniform mesh. A mesh graded to the
    solution (:func:`equidistributed_grid`) needs far fewer intervals for the
    same accuracy, because v changes fast only near t = 0 and t = T_f.
    """

    intervals: int
    grid: tuple = None

    name = "multiple_shooting"

    def breakpoints(self, Tf):
        """Mesh times 0 = t_0 < ... < t_K = Tf."""
        if self.intervals < 1:
            raise InputError("intervals must be >= 1")
        if self.grid is None:
            return np.linspace(0.0, Tf, self.intervals + 1)
        g = np.asarray(self.grid, dtype=float)
        if g.shape != (self.intervals + 1,) or g[0] != 0.0 or g[-1] != 1.0 \
                or not np.all(np.diff(g) > 0):
            raise InputError(f"MultipleShooting grid must be {self.intervals + 1} increasing "
                                    "fractions from 0 to 1")
        return g * Tf


def equidistributed_grid(t, density, intervals, step_tolerance=0.0):
    """Breakpoints (fractions of [t_0, t_end]) that give every interval the same int density dt.

    ``density`` > 0 is sampled at the increasing times ``t`` and integrated with
    the trapezoidal rule; for piecewise-constant controls the local cost error
    on an interval of length h is ~ h^3 |v'|^2, which the density |v'|^{2/3}
    equidistributes (de Boor's criterion). With ``step_tolerance`` > 0, each run of
    consecutive steps whose largest and smallest differ by at most that factor is made
    uniform (same breakpoints at its ends, same number of steps): exact shooting then
    needs one matrix exponential per run instead of one per step. Returns a tuple for
    :class:`MultipleShooting`.
    """
    t = np.asarray(t, dtype=float)
    rho = np.asarray(density, dtype=float)
    cum = np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]) * np.diff(t))])
    if not cum[-1] > 0:
        return tuple(np.linspace(0.0, 1.0, intervals + 1))
    tk = np.interp(np.linspace(0.0, cum[-1], intervals + 1), cum, t)
    g = (tk - t[0]) / (t[-1] - t[0])
    g[0], g[-1] = 0.0, 1.0
    g = np.maximum.accumulate(g)
    if step_tolerance > 0:
        g = _uniform_runs(g, step_tolerance)
    return tuple(g)


def _uniform_runs(g, tol):
    """Breakpoints ``g`` with each run of steps within a factor 1 + tol made uniform."""
    h = np.diff(g)
    out = [g[:1]]
    i = 0
    while i < len(h):
        j, lo, hi = i + 1, h[i], h[i]
        while j < len(h) and max(hi, h[j]) <= (1 + tol) * min(lo, h[j]):
            lo, hi = min(lo, h[j]), max(hi, h[j])
            j += 1
        out.append(g[i] + (g[j] - g[i]) * np.arange(1, j - i + 1) / (j - i))
        out[-1][-1] = g[j]
        i = j
    return np.concatenate(out)


@dataclass(frozen=True)
class Collocation:
    """Direct collocation, ``degree`` points per interval (``scheme`` "radau" or "legendre").

    States are polynomials on each interval; v is free at each collocation
    point; the cost uses the Gauss-type quadrature on the collocation points.
    """

    intervals: int
    degree: int = 3
    scheme: str = "radau"

    name = "collocation"


@dataclass
class FiniteHorizonResult:
    """A transcription's solve.

    Attributes
    ----------
    status : str
        "solved" or the reason it is a failed row (the solver's own status).
    solver_status : str
        The inner solver's return status, as it reported it.
    cost : float or None
        The transcription's optimum (None if failed).
    t_u, v : ndarray
        Times and values of the control (stage start for shooting, collocation points).
    t_x, x : ndarray
        Mesh times and states (xbar(0) included).
    dynamics_violation : float
        max |A w - b| / max(1, |b|) of the transcribed dynamics at the point.
    seconds_setup, seconds_solve : float
    iterations : int or None
    """

    method: str
    solver: str
    intervals: int
    status: str
    solver_status: str
    cost: object
    t_u: np.ndarray = None
    v: np.ndarray = None
    t_x: np.ndarray = None
    x: np.ndarray = None
    dynamics_violation: float = np.inf
    seconds_setup: float = 0.0
    seconds_solve: float = 0.0
    iterations: object = None
    extra: dict = field(default_factory=dict)

    @property
    def success(self):
        return self.status == "solved"


@dataclass
class _Stages:
    """The transcription in stage form, for the Riccati recursion.

    Stage k (k = 0..K-1) has state x_k (x_0 = xbar(0)), input u_k, cost
    1/2 [x; u]' [[Q, S], [S', R]] [x; u], stage constraints Cx x + Cu u = 0 and
    dynamics x_{k+1} = Fx x + Fu u. ``types[kind[k]]`` holds stage k's matrices
    (a uniform mesh has one type). ``iu``/``ix`` locate u_k / x_k in w, and
    ``rc``/``rg`` the first stage-constraint and gap row of stage k in A.
    """

    x0: np.ndarray
    types: list
    kind: np.ndarray
    iu: np.ndarray
    ix: np.ndarray
    rc: np.ndarray
    rg: np.ndarray

    def positions(self):
        """Index arrays of u_k (K x nu) and x_1..x_K (K x N) in w, and of the gap rows
        (K x N) and stage-constraint rows (K x ng) in A."""
        ng, nu = self.types[0]["Cu"].shape
        N = self.types[0]["Fx"].shape[0]
        return (self.iu[:, None] + np.arange(nu), self.ix[1:, None] + np.arange(N),
                self.rg[:, None] + np.arange(N), self.rc[:, None] + np.arange(ng))

    def place(self, U, X, lk, mu, nw, nrow):
        """(w, lam) in the assembled order from inputs U (K x nu), states X (K+1 x N, row 0
        x_0), gap multipliers lk (K x N) and stage-constraint multipliers mu (K x ng)."""
        iu, ix, rg, rc = self.positions()
        w, lam = np.zeros(nw), np.zeros(nrow)
        w[iu] = U
        w[ix] = X[1:]
        lam[rg] = lk
        if mu.shape[1]:
            lam[rc] = mu
        return w, lam

    def inputs(self, back, X, V, lk, ue=0.0, qu=0.0):
        """Each stage's input u_k = E x_k + Z nu_k + ue_k from its reduced input nu_k (V) and
        its stage-constraint multipliers mu_k = -(Cu^+)' (S' x_k + R u_k + qu_k + Fu' lam_k)
        from stationarity in u_k; ``back[type]`` = (E, Z, Cu^+) of ``_condensed_type``.
        Returns (U, mu); without stage constraints U is V."""
        ng, nu = self.types[0]["Cu"].shape
        K = len(self.kind)
        if ng == 0:
            return V, np.empty((K, 0))
        ue, qu = np.broadcast_to(ue, (K, nu)), np.broadcast_to(qu, (K, nu))
        U, mu = np.empty((K, nu)), np.empty((K, ng))
        for ti, t in enumerate(self.types):
            idx = np.flatnonzero(self.kind == ti)
            E, Z, pinv = back[ti]
            U[idx] = X[idx] @ E.T + V[idx] @ Z.T + ue[idx]
            ru = X[idx] @ t["S"] + U[idx] @ t["R"].T + qu[idx] + lk[idx] @ t["Fu"]  # = -Cu' mu
            mu[idx] = -ru @ pinv
        return U, mu


class _QP:
    """min 1/2 w'Hw + g'w + c  s.t.  A w = b, with per-stage sizes for HPIPM.

    ``H`` and ``A`` may be given as callables that assemble them: they are then built on
    first use only (a CasADi solver needs them; the Riccati recursion and the checks of a
    stage-form QP use the stage-wise products of :meth:`dot`, which on the 7 x 7 grids'
    graded meshes (K ~ 7000 stages, 7e7 nonzeros) saved the assembly's 40 s, measured).
    """

    def __init__(self, H, g, c, A, b, nx, nu, ng, unpack, stages=None):
        self._H, self._A = H, A
        self.g, self.c, self.b = g, c, b
        self.nx, self.nu, self.ng, self.unpack = nx, nu, ng, unpack
        self.stages = stages
        self.nw = len(g)
        self.nrow = len(b)
        self._ops = _StageOps(stages, self.nw, self.nrow) if stages is not None else None

    @property
    def H(self):
        if callable(self._H):
            self._H = self._H()
        return self._H

    @property
    def A(self):
        if callable(self._A):
            self._A = self._A()
        return self._A

    def dot(self, which, v, absolute=False):
        """H v, A v or A' v (``which`` "H", "A", "AT"); with ``absolute``, the same product
        with |H|, |A| (v is then the caller's |v|). Stage by stage when the QP has a stage
        form, else by the assembled sparse matrix."""
        if self._ops is not None:
            return self._ops.dot(which, v, absolute)
        M = self.H if which == "H" else self.A
        if absolute:
            M = abs(M)
        return M.T @ v if which == "AT" else M @ v


class _StageOps:
    """Products with the Hessian and constraint matrix of a stage-form QP (:class:`_Stages`),
    one GEMM per stage type and block, without assembling them.

    Stage k contributes 1/2 [x_k; u_k]' [[Q, S], [S', R]] [x_k; u_k] to the cost (x_0 is not
    a variable: its terms are in g and b), the rows Cx x_k + Cu u_k and
    Fx x_k + Fu u_k - x_{k+1}.
    """

    def __init__(self, st, nw, nrow):
        self.st, self.nw, self.nrow = st, nw, nrow
        kind = np.asarray(st.kind)
        self.K = len(kind)
        t0 = st.types[0]
        self.N, self.nu, self.ng = t0["Fx"].shape[0], t0["Cu"].shape[1], t0["Cu"].shape[0]
        self.groups = [(np.flatnonzero(kind == i), t) for i, t in enumerate(st.types)]
        self.groups = [(idx, t) for idx, t in self.groups if idx.size]
        self.iu, self.ix, self.rg, self.rc = st.positions()

    def dot(self, which, v, absolute):
        f = np.abs if absolute else (lambda M: M)
        K, N, nu, ng = self.K, self.N, self.nu, self.ng
        if which in ("H", "A"):
            X = np.zeros((K + 1, N))
            X[1:] = v[self.ix]
            U = v[self.iu]
        if which == "H":
            out_u, out_x = np.empty((K, nu)), np.zeros((K + 1, N))
            for idx, t in self.groups:
                out_u[idx] = U[idx] @ f(t["R"]).T + X[idx] @ f(t["S"])
                out_x[idx] = X[idx] @ f(t["Q"]).T + U[idx] @ f(t["S"]).T
            out = np.zeros(self.nw)
            out[self.iu] = out_u
            out[self.ix] = out_x[1:]
            return out
        if which == "A":
            out = np.zeros(self.nrow)
            gap = np.empty((K, N))
            col = np.empty((K, ng))
            for idx, t in self.groups:
                gap[idx] = X[idx] @ f(t["Fx"]).T + U[idx] @ f(t["Fu"]).T
                if ng:
                    col[idx] = X[idx] @ f(t["Cx"]).T + U[idx] @ f(t["Cu"]).T
            out[self.rg] = gap + X[1:] if absolute else gap - X[1:]
            if ng:
                out[self.rc] = col
            return out
        # A' v: u_k gets Cu' mu_k + Fu' pi_k, x_k (k >= 1) Cx' mu_k + Fx' pi_k - pi_{k-1}
        P = v[self.rg]
        Mu = v[self.rc] if ng else np.zeros((K, 0))
        out_u, out_x = np.empty((K, nu)), np.zeros((K + 1, N))
        for idx, t in self.groups:
            out_u[idx] = P[idx] @ f(t["Fu"]) + Mu[idx] @ f(t["Cu"])
            out_x[idx] = P[idx] @ f(t["Fx"]) + Mu[idx] @ f(t["Cx"])
        out_x[1:] += P if absolute else -P
        out = np.zeros(self.nw)
        out[self.iu] = out_u
        out[self.ix] = out_x[1:]
        return out


def _blocks_to_csc(shape, placements):
    """Sparse matrix from repeated dense blocks: each placement (r0, c0, B) puts the block B
    with its top-left corner at every (r0[i], c0[i]); only B's nonzeros are replicated."""
    rows, cols, vals = [], [], []
    for r0, c0, B in placements:
        r0, c0 = np.asarray(r0), np.asarray(c0)
        p, q = np.nonzero(B)
        v = np.asarray(B)[p, q]
        rows.append((r0[:, None] + p[None, :]).ravel())
        cols.append((c0[:, None] + q[None, :]).ravel())
        vals.append(np.broadcast_to(v, (len(r0), len(v))).ravel())
    M = sp.csc_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                      shape=shape)
    M.eliminate_zeros()
    return M


def _shooting_hessian(Gs, N, m):
    """Block-diagonal Hessian of the shooting QP in w = [u_0, x_1, u_1, ..., x_K], built as CSR
    directly (row by row the blocks are contiguous): G_0's u-block, then G_k on [x_k, u_k]."""
    K = len(Gs)
    nz = N + m
    nvar = K * nz
    data = np.concatenate([Gs[0][N:, N:].ravel(), Gs[1:].ravel()])
    cols0 = np.tile(np.arange(m), m)
    rows_blk = np.arange(1, K)[:, None, None] * nz - N       # x_k starts at k(N+m) - N
    cols_rest = np.broadcast_to(rows_blk + np.arange(nz)[None, None, :], (K - 1, nz, nz))
    indices = np.concatenate([cols0, cols_rest.ravel()])
    lengths = np.concatenate([np.full(m, m), np.full((K - 1) * nz, nz), np.zeros(N, dtype=int)])
    indptr = np.concatenate([[0], np.cumsum(lengths)])
    H = sp.csr_matrix((data, indices, indptr), shape=(nvar, nvar))
    H.eliminate_zeros()
    return H


def _shooting_gaps(Phis, Gams):
    """Gap rows Phi_k x_k + Gam_k u_k - x_{k+1} (x_0 eliminated) as CSR, built directly: row
    (k, i) holds [Phi_k[i], Gam_k[i]] on the contiguous columns of [x_k, u_k], then -1 at x_{k+1}."""
    K, N, m = Gams.shape
    nz = N + m
    nvar = K * nz
    first = np.concatenate([Gams[0], -np.ones((N, 1))], axis=1)           # row k = 0: no x_0
    rest = np.concatenate([Phis[1:], Gams[1:], -np.ones((K - 1, N, 1))], axis=2)
    data = np.concatenate([first.ravel(), rest.ravel()])
    c_first = np.concatenate([np.broadcast_to(np.arange(m), (N, m)),
                              (m + np.arange(N))[:, None]], axis=1)       # x_1 starts at m
    start = np.arange(1, K)[:, None, None] * nz - N                          # x_k
    c_rest = np.concatenate([np.broadcast_to(start + np.arange(nz)[None, None, :], (K - 1, N, nz)),
                             start + nz + np.arange(N)[None, :, None]], axis=2)
    indices = np.concatenate([c_first.ravel(), c_rest.ravel()])
    lengths = np.concatenate([np.full(N, m + 1), np.full((K - 1) * N, nz + 1)])
    indptr = np.concatenate([[0], np.cumsum(lengths)])
    A = sp.csr_matrix((data, indices, indptr), shape=(K * N, nvar))
    A.eliminate_zeros()
    return A


class FiniteHorizonOCP:
    """Problem (4) on [0, Tf] from xbar0, with free end state (no terminal cost)."""

    def __init__(self, problem, xbar0, Tf):
        if not Tf > 0:
            raise InputError(f"Tf must be positive, got {Tf}")
        self.problem = problem
        self.xbar0 = np.asarray(xbar0, dtype=float)
        if self.xbar0.shape != (problem.N,):
            raise InputError(f"xbar0 must have {problem.N} entries")
        self.Tf = float(Tf)

    # --- assembling ---------------------------------------------------------
    def _shooting(self, tk):
        pr = self.problem
        N, m = pr.N, pr.m
        K = len(tk) - 1
        hs = np.diff(tk)
        Axi = np.zeros((N + m, N + m))
        Axi[:N, :N] = pr.Abar
        Axi[:N, N:] = pr.Bbar
        Mxi = np.zeros((N + m, N + m))
        Mxi[:N, :N] = pr.Qbar
        Mxi[N:, N:] = pr.R
        # one Van Loan exponential per distinct step length (one for a uniform mesh); steps that
        # differ only by the rounding of their breakpoints (8 eps T_f) count as one
        key = np.round(hs / (8 * np.finfo(float).eps * tk[-1])).astype(np.int64)
        _, first, inv = np.unique(key, return_index=True, return_inverse=True)
        uniq = hs[first]
        PhiG = [van_loan_cost(Axi, Mxi, h) for h in uniq]
        Phis = np.array([P[:N, :N] for P, _ in PhiG])[inv]
        Gams = np.array([P[:N, N:] for P, _ in PhiG])[inv]
        Gs = np.array([G for _, G in PhiG])[inv]
        # w = [u0, x1, u1, x2, ..., u_{K-1}, x_K]; stage k block [x_k, u_k] (x_0 absent)
        nvar = K * (m + N)
        iu = np.arange(K) * (N + m)                  # u_k at k(N+m)
        ix = np.concatenate([[-1], np.arange(1, K + 1) * (N + m) - N])   # x_k at k(N+m) - N
        # stage k >= 1: [x_k, u_k] is contiguous in w, so its Hessian block is the Van Loan
        # cost matrix G_k itself; stage 0 keeps only its u_0 block (x_0 is eliminated)
        g = np.zeros(nvar)
        g[:m] = Gs[0][:N, N:].T @ self.xbar0
        c = 0.5 * float(self.xbar0 @ Gs[0][:N, :N] @ self.xbar0)
        gap = np.arange(K) * N
        b = np.zeros(K * N)
        b[:N] = -Phis[0] @ self.xbar0

        def unpack(w):
            V = np.array([w[iu[k]:iu[k] + m] for k in range(K)])
            X = np.vstack([self.xbar0] + [w[ix[k]:ix[k] + N] for k in range(1, K + 1)])
            return tk[:-1].copy(), V, tk.copy(), X

        types = [{"Q": G[:N, :N], "S": G[:N, N:], "R": G[N:, N:], "Fx": P[:N, :N], "Fu": P[:N, N:],
                  "Cx": np.zeros((0, N)), "Cu": np.zeros((0, m))} for P, G in PhiG]
        stages = _Stages(self.xbar0, types, np.asarray(inv).ravel(), iu, ix, gap, gap)
        qp = _QP(lambda: _shooting_hessian(Gs, N, m), g, c, lambda: _shooting_gaps(Phis, Gams),
                 b, [0] + [N] * K, [m] * K + [0], [0] * (K + 1), unpack, stages)
        qp.Phis, qp.Gams = Phis, Gams
        return qp

    def _collocation(self, K, d, scheme):
        pr = self.problem
        N, m = pr.N, pr.m
        h = self.Tf / K
        tau = np.array(ca.collocation_points(d, scheme))
        nodes = np.concatenate([[0.0], tau])
        # Lagrange basis on nodes: derivative matrix C[j, r] = L_j'(tau_r), end values D_j = L_j(1)
        C = np.zeros((d + 1, d + 1))
        D = np.zeros(d + 1)
        for j in range(d + 1):
            p = np.poly1d([1.0])
            for r in range(d + 1):
                if r != j:
                    p *= np.poly1d([1.0, -nodes[r]]) / (nodes[j] - nodes[r])
            D[j] = p(1.0)
            dp = p.deriv()
            for r in range(d + 1):
                C[j, r] = dp(nodes[r])
        # quadrature weights on the collocation points (Gauss-Radau / Gauss-Legendre)
        wq = np.zeros(d)
        for j in range(d):
            p = np.poly1d([1.0])
            for r in range(d):
                if r != j:
                    p *= np.poly1d([1.0, -tau[r]]) / (tau[j] - tau[r])
            wq[j] = p.integ()(1.0)
        # stage k variables u_k = [v_{k,1..d}, X_{k,1..d}], then x_{k+1}
        nu_k = d * (m + N)
        nvar = K * (nu_k + N)
        iu = [k * (nu_k + N) for k in range(K)]
        ix = [None] + [k * (nu_k + N) - N for k in range(1, K + 1)]
        vpos = lambda k, r: iu[k] + r * m                   # noqa: E731
        # stage form (every interval alike): u = [v_1..v_d, X_1..X_d], x_k enters the
        # collocation rows through C[0, r] and the gap through D[0]
        Cx = np.vstack([C[0, r] * np.eye(N) for r in range(1, d + 1)])
        Cu = np.zeros((d * N, nu_k))
        for r in range(1, d + 1):
            rs = slice((r - 1) * N, r * N)
            Cu[rs, (r - 1) * m:r * m] = -h * pr.Bbar
            for j in range(1, d + 1):
                blk = C[j, r] * np.eye(N) - (h * pr.Abar if j == r else 0.0)
                Cu[rs, d * m + (j - 1) * N:d * m + j * N] = blk
        Fu = np.zeros((N, nu_k))
        for j in range(1, d + 1):
            Fu[:, d * m + (j - 1) * N:d * m + j * N] = D[j] * np.eye(N)
        Ru = sla.block_diag(*([h * wq[r] * pr.R for r in range(d)]
                              + [h * wq[r] * pr.Qbar for r in range(d)]))
        typ = {"Q": np.zeros((N, N)), "S": np.zeros((N, nu_k)), "R": Ru, "Fx": D[0] * np.eye(N),
               "Fu": Fu, "Cx": Cx, "Cu": Cu}
        # constraints per stage: d*N collocation rows (Cx x_k + Cu u_k = 0), then the N gap rows
        # (Fx x_k + Fu u_k - x_{k+1} = 0); x_0 = xbar0 moves to the right-hand side
        nrow = K * (d + 1) * N
        first = np.arange(K) * (d + 1) * N
        iu, ixa = np.array(iu), np.array([-1] + ix[1:])
        CF = np.vstack([Cu, Fu])
        CFx = np.vstack([Cx, D[0] * np.eye(N)])
        A = _blocks_to_csc((nrow, nvar), [(first, iu, CF), (first[1:], ixa[1:K], CFx),
                                          (first + d * N, ixa[1:], -np.eye(N))])
        b = np.zeros(nrow)
        b[:(d + 1) * N] = -CFx @ self.xbar0
        H = _blocks_to_csc((nvar, nvar), [(iu, iu, Ru)])
        g = np.zeros(nvar)
        stages = _Stages(self.xbar0, [typ], np.zeros(K, dtype=int), iu, ixa, first, first + d * N)

        def unpack(w):
            tu = np.array([(k + tau[r]) * h for k in range(K) for r in range(d)])
            V = np.array([w[vpos(k, r):vpos(k, r) + m] for k in range(K) for r in range(d)])
            X = np.vstack([self.xbar0] + [w[ix[k]:ix[k] + N] for k in range(1, K + 1)])
            return tu, V, np.arange(K + 1) * h, X

        # HPIPM stage form: gap rows last in each stage; collocation rows are "lincon" (ng)
        return _QP(H, g, 0.0, A, b, [0] + [N] * K, [nu_k] * K + [0],
                   [d * N] * K + [0], unpack, stages)

    def transcribe(self, method):
        if isinstance(method, MultipleShooting):
            return self._shooting(method.breakpoints(self.Tf))
        if isinstance(method, Collocation):
            if method.scheme not in ("radau", "legendre"):
                raise InputError(f"collocation scheme must be 'radau' or 'legendre', got "
                                        f"{method.scheme!r}")
            return self._collocation(method.intervals, method.degree, method.scheme)
        raise InputError(f"unknown transcription {method!r}; use MultipleShooting(...) "
                                "or Collocation(...)")

    # --- solving --------------------------------------------------------------
    def solve(self, method, solver="hpipm", options=None):
        """Transcribe with ``method`` and solve with ``solver``; see :class:`FiniteHorizonResult`."""
        if solver not in ALL_SOLVERS:
            raise InputError(f"unknown solver {solver!r}; choose one of "
                                    f"{', '.join(ALL_SOLVERS)}")
        t0 = time.perf_counter()
        qp = self.transcribe(method)
        name = method.name
        K = method.intervals
        try:
            w, stats, t_setup, t_solve = _solve_qp(qp, solver, options or {})
        except RuntimeError as exc:
            return FiniteHorizonResult(name, solver, K, f"failed: {exc}".splitlines()[0][:300],
                                       "exception", None,
                                       seconds_setup=time.perf_counter() - t0)
        sstat = str(stats.get("return_status", stats.get("success")))
        viol = float(np.abs(qp.dot("A", w) - qp.b).max() / max(1.0, np.abs(qp.b).max()))
        Hw = qp.dot("H", w)
        cost = float(0.5 * w @ Hw + qp.g @ w + qp.c)
        grad = Hw + qp.g
        stat_res = float(np.abs(grad + qp.dot("AT", stats["lam"])).max()
                         / max(np.abs(grad).max(), np.abs(qp.g).max(), 1e-300))
        ok = bool(stats.get("success", False))
        if not ok:
            status = f"failed: solver reported {sstat}"
        elif not np.isfinite(viol) or viol > DYNAMICS_TOL:
            status = f"failed: point violates the dynamics by {viol:.1e} (solver said {sstat})"
        elif not np.isfinite(stat_res) or stat_res > STATIONARITY_TOL:
            status = f"failed: stationarity residual {stat_res:.1e} (solver said {sstat})"
        else:
            status = "solved"
        tu, V, tx, X = qp.unpack(w)
        return FiniteHorizonResult(name, solver, K, status, sstat, cost if status == "solved" else None,
                                   tu, V, tx, X, viol, t_setup, t_solve, stats.get("iter_count"),
                                   {"candidate_cost": cost, "stationarity": stat_res,
                                    "grid": getattr(method, "grid", None),
                                    "kkt_residuals": stats.get("kkt_residuals")})


def _casadi_sparse(M):
    M = sp.csc_matrix(M)
    M.sum_duplicates()
    M.sort_indices()
    return ca.DM(ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist()),
                 M.data.tolist())


#: Tolerances set explicitly for every solver (chosen from measurements, docs/methods.md).
DEFAULT_OPTIONS = {
    # HPIPM's residual tolerances are absolute: below ~1e-6 it stalls at max-iter on these
    # equality-only QPs although its Riccati recursion has the exact point after 1-2
    # iterations (measured); the point is then verified here (dynamics, stationarity).
    "hpipm": {"error_on_fail": False, "hpipm": {"mode": "robust", "iter_max": 100,
                                                "res_g_max": 1e-6, "res_b_max": 1e-6,
                                                "res_d_max": 1e-6, "res_m_max": 1e-6}},
    "qpoases": {"printLevel": "none", "sparse": True, "error_on_fail": False},
    "osqp": {"error_on_fail": False, "osqp": {"eps_abs": 1e-12, "eps_rel": 1e-12, "max_iter": 200000, "polish": True,
                      "verbose": False}},
    "proxqp": {"error_on_fail": False, "proxqp": {"eps_abs": 1e-11, "max_iter": 10000}},
    "daqp": {"error_on_fail": False},
    "ipopt": {"ipopt": {"tol": 1e-12, "print_level": 0, "hessian_constant": "yes",
                        "jac_c_constant": "yes", "jac_d_constant": "yes",
                        "mehrotra_algorithm": "yes", "sb": "yes"}, "print_time": False},
    "fatrop": {"structure_detection": "auto", "print_time": False, "fatrop": {"print_level": 0, "tol": 1e-11}},
}


def _merge(a, b):
    out = dict(a)
    for k, v in b.items():
        out[k] = _merge(out[k], v) if isinstance(v, dict) and isinstance(out.get(k), dict) else v
    return out


#: Conic solvers built for a sparsity pattern, reused for the next QP of the same pattern
#: (CasADi's conic set-up for HPIPM grows about quadratically with the stages; the data of
#: a call do not enter it). At most ``_CONIC_CACHE_SIZE`` are kept.
_CONIC_CACHE = {}
_CONIC_CACHE_SIZE = 8


def clear_conic_cache():
    """Forget the conic solvers built so far (the next QP of each pattern is set up anew)."""
    _CONIC_CACHE.clear()


def _conic(solver, H, A, opts):
    key = (solver, H.sparsity().hash(), A.sparsity().hash(), repr(opts))
    for Hs, As, S in _CONIC_CACHE.get(key, ()):
        if Hs.is_equal(H.sparsity()) and As.is_equal(A.sparsity()):
            return S
    S = ca.conic("fh", solver, {"h": H.sparsity(), "a": A.sparsity()}, opts)
    if sum(len(v) for v in _CONIC_CACHE.values()) >= _CONIC_CACHE_SIZE:
        _CONIC_CACHE.clear()
    _CONIC_CACHE.setdefault(key, []).append((H.sparsity(), A.sparsity(), S))
    return S


def _stage_eliminated(qp):
    """The QP in (x_k, nu_k) with every stage's constraints Cx x_k + Cu u_k = 0 eliminated,
    u_k = E x_k + Z nu_k (``_condensed_type``), and the map of its (w, lam) back to ``qp``'s.

    The reduced QP has the shooting form (stage blocks on [x_k, nu_k], gap rows only), so a
    stage-wise solver gets N states and nu - ng inputs per stage and no general constraints,
    instead of nu inputs and ng two-sided equality rows. The gap multipliers are the same
    rows' multipliers; the stage-constraint ones follow from stationarity in u_k,
    mu_k = -(Cu^+)' (S' x_k + R u_k + Fu' lam_k) (:meth:`_Stages.inputs`, as in the Riccati
    recursion).
    """
    st = qp.stages
    red, back = zip(*(_condensed_type(t) for t in st.types))
    kind = np.asarray(st.kind)
    K, N = len(kind), st.types[0]["Fx"].shape[0]
    nv = red[0][1].shape[1]
    Ar = np.stack([r[0] for r in red])[kind]
    Br = np.stack([r[1] for r in red])[kind]
    Gt = np.stack([np.block([[r[2], r[3]], [r[3].T, r[4]]]) for r in red])
    Gs = Gt[kind]
    x0 = st.x0
    g = np.zeros(K * (N + nv))
    g[:nv] = Gs[0][:N, N:].T @ x0
    b = np.zeros(K * N)
    b[:N] = -Ar[0] @ x0
    reduced = _QP(_shooting_hessian(Gs, N, nv), g, 0.5 * float(x0 @ Gs[0][:N, :N] @ x0),
                  _shooting_gaps(Ar, Br), b, [0] + [N] * K, [nv] * K + [0], [0] * (K + 1), None)
    iu_r = np.arange(K) * (N + nv)
    ix_r = np.arange(1, K + 1) * (N + nv) - N

    def expand(wr, lam_r):
        X = np.vstack([x0, wr[ix_r[:, None] + np.arange(N)]])
        V = wr[iu_r[:, None] + np.arange(nv)]
        lk = lam_r.reshape(K, N)
        U, mu = st.inputs(back, X, V, lk)
        return st.place(U, X, lk, mu, qp.nw, qp.nrow)
    return reduced, expand


#: Solvers given the collocation QP with its stage constraints eliminated: HPIPM treats an
#: equality row as a two-sided inequality (two slacks), and on the 7 x 7 grids' 50-interval
#: Radau QP (68 states, 261 inputs, 204 such rows per stage) it took 12-15 s and 15-30
#: iterations, against about 0.3 s for the eliminated form (measured).
ELIMINATE_STAGE_CONSTRAINTS = ("hpipm",)


def _solve_qp(qp, solver, options):
    opts = _merge(DEFAULT_OPTIONS.get(solver, {}), options)
    n, nc = qp.nw, qp.nrow
    if solver in ELIMINATE_STAGE_CONSTRAINTS and qp.stages is not None and any(qp.ng):
        t0 = time.perf_counter()
        reduced, expand = _stage_eliminated(qp)
        t1 = time.perf_counter()
        wr, stats, t_setup, t_solve = _solve_qp(reduced, solver, options)
        w, stats["lam"] = expand(wr, stats["lam"])
        stats["stage_constraints"] = "eliminated"
        return w, stats, t_setup + (t1 - t0), t_solve
    if solver in RECURSION_SOLVERS:
        if options:
            raise InputError(f"solver 'riccati' takes no options, got {sorted(options)}")
        return _solve_riccati(qp)
    if solver in KKT_SOLVERS:
        t0 = time.perf_counter()
        # equality-constrained QP: [[H, A^T], [A, 0]] [w; lam] = [-g; b] (lam as in H w + g + A^T lam = 0)
        KKT = _casadi_sparse(sp.bmat([[qp.H, qp.A.T], [qp.A, None]], format="csc"))
        L = ca.Linsol("kkt", solver.split("-", 1)[1], KKT.sparsity())
        t1 = time.perf_counter()
        z = np.array(L.solve(KKT, ca.DM(np.concatenate([-qp.g, qp.b])))).ravel()
        t2 = time.perf_counter()
        ok = bool(np.all(np.isfinite(z)))
        stats = {"success": ok, "return_status": "factorised" if ok else "non-finite solution",
                 "iter_count": 0, "lam": z[n:]}
        return z[:n], stats, t1 - t0, t2 - t1
    # HPIPM and fatrop want the rows stage by stage, each gap first; fatrop also wants the gaps
    # written x_{k+1} - F(x_k, u_k) (the assembly has F - x_{k+1}), otherwise it throws
    # "Structure mismatch" (measured on every scenario before this reordering)
    perm = _hpipm_rows(qp) if solver in ("hpipm", "fatrop") else np.arange(nc)
    sign = np.ones(nc)
    if solver == "fatrop":
        sign[_gap_rows(qp)] = -1.0
    H = _casadi_sparse(qp.H)
    A, b = _casadi_sparse((sp.diags(sign) @ qp.A)[perm]), (sign * qp.b)[perm]
    t0 = time.perf_counter()
    if solver in QP_SOLVERS:
        if solver == "hpipm":
            opts = _merge({"N": len(qp.nu) - 1, "nx": qp.nx, "nu": qp.nu, "ng": qp.ng}, opts)
        S = _conic(solver, H, A, opts)
        t1 = time.perf_counter()
        sol = S(h=H, g=qp.g, a=A, lba=b, uba=b, lbx=-np.inf * np.ones(n), ubx=np.inf * np.ones(n))
        t2 = time.perf_counter()
        stats = dict(S.stats())
        stats["lam"] = np.empty(nc)
        stats["lam"][perm] = np.array(sol["lam_a"]).ravel()
        return np.array(sol["x"]).ravel(), stats, t1 - t0, t2 - t1
    if solver == "fatrop":
        opts = _merge({"equality": [True] * nc}, opts)
    w = ca.MX.sym("w", n)
    f = 0.5 * ca.dot(w, ca.mtimes(H, w)) + ca.dot(ca.DM(qp.g), w)
    g = ca.mtimes(A, w)
    S = ca.nlpsol("fh", solver, {"x": w, "f": f, "g": g}, opts)
    t1 = time.perf_counter()
    sol = S(x0=np.zeros(n), lbg=b, ubg=b)
    t2 = time.perf_counter()
    stats = dict(S.stats())
    stats["lam"] = np.empty(nc)
    stats["lam"][perm] = np.array(sol["lam_g"]).ravel()
    stats["lam"] *= sign
    return np.array(sol["x"]).ravel(), stats, t1 - t0, t2 - t1


def _condensed_type(t):
    """Stage type with its stage constraints Cx x + Cu u = 0 eliminated: u = E x + Z nu.

    Z is an orthonormal basis of ker Cu and E = -Cu^+ Cx, both from one QR of Cu';
    returns (A, B, Q, S, R) of the reduced stage in (x, nu), and (E, Z, Cu^+)
    to map back (u_e = Cu^+ e solves Cu u_e = e) and to recover the stage multipliers
    (mu = -Cu^+' r for a stationarity residual r in u). Raises NumericalFailure if Cu has
    numerically dependent rows (rank decided relative to |Cu|).
    """
    Cx, Cu = t["Cx"], t["Cu"]
    ng, nu = Cu.shape
    if ng == 0:
        E, Z, pinv = np.zeros((nu, Cx.shape[1])), np.eye(nu), np.zeros((nu, 0))
    else:
        Qf, Rf = sla.qr(Cu.T)
        Q1, R1, Z = Qf[:, :ng], Rf[:ng, :ng], Qf[:, ng:]
        dr = np.abs(np.diag(R1))
        if dr.min() <= 1e3 * ng * np.finfo(float).eps * np.abs(Cu).max():
            raise NumericalFailure("stage constraints are rank deficient: cannot eliminate them")
        pinv = Q1 @ sla.solve_triangular(R1, np.eye(ng), trans="T")    # Cu^+ = Q1 R1^{-T}
        E = -pinv @ Cx
    Q, S, R = t["Q"], t["S"], t["R"]
    # cost in (x, nu): [x; u] = [[I, 0], [E, Z]] [x; nu]
    Qr = Q + S @ E + E.T @ S.T + E.T @ R @ E
    Sr = (S + E.T @ R) @ Z
    Rr = Z.T @ R @ Z
    return (t["Fx"] + t["Fu"] @ E, t["Fu"] @ Z, (Qr + Qr.T) / 2, Sr, (Rr + Rr.T) / 2), \
        (E, Z, pinv)


#: Iterative refinement of the recursion's KKT solution: at most this many correction
#: solves, each reusing the factorisation (on the 7 x 7 checkerboard, |P-| = 3e7, one pass
#: leaves a componentwise KKT residual up to 1.2e-7 and 1-2 corrections 4e-16; measured).
RICCATI_REFINEMENT_STEPS = DEFAULTS.riccati_refinement_steps


class _RiccatiFactor:
    """The backward Riccati factorisation of a stage-form KKT system (see ``_solve_riccati``).

    Every stage must have the same input and stage-constraint sizes (true of both
    transcriptions). Per stage it keeps P_{k+1}, the gain K_k, the reduced Hessian M_k and
    the closed loop A_k - B_k K_k, so that a solve is one matrix-vector product per stage
    in sequence and batched products otherwise.
    """

    def __init__(self, st):
        self.st = st
        self.red, self.back = zip(*(_condensed_type(t) for t in st.types))
        sizes = {t["Cu"].shape for t in st.types}
        if len(sizes) != 1:
            raise NumericalFailure("Riccati recursion: stages of different sizes are not supported")
        (self.ng, self.nu), = sizes
        K = len(st.kind)
        N = st.types[0]["Fx"].shape[0]
        nv = self.red[0][1].shape[1]
        self.N, self.K, self.nv = N, K, nv
        self.P = np.empty((K + 1, N, N))
        self.P[K] = 0.0
        self.gain = np.empty((K, nv, N))
        self.M = np.empty((K, nv, nv))
        self.Acl = np.empty((K, N, N))
        for k in range(K - 1, -1, -1):
            A, B, Q, S, R = self.red[st.kind[k]]
            P = self.P[k + 1]
            PAB = P @ np.hstack([A, B])
            PA, PB = PAB[:, :N], PAB[:, N:]
            Sux = S.T + B.T @ PA
            M = R + B.T @ PB
            # LAPACK directly: scipy's cho_factor/cho_solve wrappers cost more than the
            # factorisation at these sizes (measured: 60 % of the recursion)
            cf, info = _potrf(M, lower=False, clean=True)
            if info != 0 or not np.all(np.isfinite(cf)):
                raise NumericalFailure(f"Riccati recursion: the reduced Hessian of stage {k} is not "
                                   f"positive definite (LAPACK potrf info {info})")
            Kk = _potrs(cf, Sux, lower=False)[0]
            Pn = Q + A.T @ PA - Sux.T @ Kk
            self.P[k] = (Pn + Pn.T) / 2
            self.gain[k], self.M[k], self.Acl[k] = Kk, M, A - B @ Kk
        self.B = np.stack([r[1] for r in self.red])[st.kind]

    def _constrained_types(self):
        """(stage indices, stage type, (E, Z, Cu^+)) of every type with stage constraints."""
        if self.ng == 0:
            return
        for ti, t in enumerate(self.st.types):
            yield np.flatnonzero(self.st.kind == ti), t, self.back[ti]

    def solve(self, x0, qu, qx, f, e, nw, nrow):
        """The stage LQ problem with x_0 = x0, linear cost terms qu[k]'u_k (K x nu) and
        qx[k]'x_k (K+1 x N, row 0 unused), dynamics x_{k+1} = Fx x_k + Fu u_k + f[k] and
        stage constraints Cx x_k + Cu u_k = e[k] (K x ng); returns (w, lambda) in the
        assembled order."""
        st, N, K = self.st, self.N, self.K
        # the reduced stage problem's linear terms, offsets and input shifts u_e (Cu u_e = e)
        qxh, fh = qx[:K].copy(), f.copy()
        rh = qu.copy() if self.ng == 0 else np.empty((K, self.nv))
        ue = np.zeros((K, self.nu))
        for idx, t, (E, Z, pinv) in self._constrained_types():
            ue[idx] = e[idx] @ pinv.T
            Rue = ue[idx] @ t["R"].T + qu[idx]
            qxh[idx] = qx[idx] + ue[idx] @ t["S"].T + Rue @ E
            rh[idx] = Rue @ Z
            fh[idx] = f[idx] + ue[idx] @ t["Fu"].T
        # affine part of V_k(x) = 1/2 x'P_k x + p_k'x: p_k = Acl_k'(P_{k+1} fh_k + p_{k+1})
        # + qxh_k - K_k' rh_k, one product per stage in sequence
        a = np.einsum("kij,kj->ki", self.P[1:], fh)
        c = qxh - np.einsum("kji,kj->ki", self.gain, rh)
        p = np.empty((K + 1, N))
        p[K] = qx[K]
        for k in range(K - 1, -1, -1):
            p[k] = self.Acl[k].T @ (p[k + 1] + a[k]) + c[k]
        y = a + p[1:]
        kff = np.linalg.solve(self.M, (rh + np.einsum("kji,kj->ki", self.B, y))[..., None])[..., 0]
        # forward: x_{k+1} = Acl_k x_k + fh_k - B_k kff_k
        off = fh - np.einsum("kij,kj->ki", self.B, kff)
        X = np.empty((K + 1, N))
        X[0] = x0
        for k in range(K):
            X[k + 1] = self.Acl[k] @ X[k] + off[k]
        nu = -np.einsum("kij,kj->ki", self.gain, X[:K]) - kff
        # costates = gradients of V_{k+1} at x_{k+1}; an adjoint sweep would amplify
        # rounding like exp(|Abar| T_f)
        lk = np.einsum("kij,kj->ki", self.P[1:], X[1:]) + p[1:]
        U, mu = st.inputs(self.back, X, nu, lk, ue, qu)
        return st.place(U, X, lk, mu, nw, nrow)


def _kkt_residuals(qp, w, lam, scale=None):
    """(-(Hw + g + A'lam), b - Aw), their largest size relative to ``scale``, and ``scale``.

    ``scale`` (default: from this point) is the size of the terms that form each residual,
    |H||w| + |g| + |A'||lam| and |b| + |A||w|: a componentwise backward error. Refinement
    steps reuse the first point's scale (it changes by the corrections only).
    """
    r1 = -(qp.dot("H", w) + qp.g + qp.dot("AT", lam))
    r2 = qp.b - qp.dot("A", w)
    if scale is None:
        aw = np.abs(w)
        scale = (np.maximum(qp.dot("H", aw, True) + np.abs(qp.g)
                            + qp.dot("AT", np.abs(lam), True), 1e-300),
                 np.maximum(np.abs(qp.b) + qp.dot("A", aw, True), 1e-300))
    rel = max(float(np.max(np.abs(r1) / scale[0], initial=0.0)),
              float(np.max(np.abs(r2) / scale[1], initial=0.0)))
    return r1, r2, rel, scale


def _solve_riccati(qp):
    """The transcription's KKT system solved exactly by the backward Riccati recursion.

    Stage constraints are eliminated first (``_condensed_type``). With P_K = 0 and,
    per stage, the reduced matrices (A, B, Q, S, R): M = R + B'PB,
    K = M^{-1}(S' + B'PA), P <- Q + A'PA - (S' + B'PA)'K. The forward pass gives
    nu_k = -K_k x_k; the gap multipliers are the costates lambda_k = grad V_{k+1}(x_{k+1}),
    the stage-constraint multipliers follow from stationarity in u by least squares.
    Then up to ``RICCATI_REFINEMENT_STEPS`` rounds of iterative refinement: the KKT
    residual is solved for a correction with the same factorisation, kept while the
    componentwise residual shrinks. Returns what ``_solve_qp`` does.

    Examples
    --------
    Through :meth:`FiniteHorizonOCP.solve`, against CasADi's sparse QR on the same KKT system:

    >>> import numpy as np
    >>> from ocp import PatternProblem, edge_graph
    >>> pr = PatternProblem(edge_graph(3, [(0, 1), (1, 2)]), np.ones(3), [0], 0.0)
    >>> fh = FiniteHorizonOCP(pr, np.array([1.0, -2.0, 0.5, 0.0]), 2.0)
    >>> a, b = (fh.solve(MultipleShooting(20), s) for s in ("riccati", "kkt-qr"))
    >>> a.status, b.status
    ('solved', 'solved')
    >>> bool(abs(a.cost - b.cost) <= 1e-12 * b.cost and a.extra["kkt_residuals"][-1] < 1e-13)
    True
    """
    st = qp.stages
    if st is None:
        raise NumericalFailure("this transcription has no stage form for the Riccati recursion")
    t0 = time.perf_counter()
    fac = _RiccatiFactor(st)
    t1 = time.perf_counter()
    K, N, nu, ng = fac.K, fac.N, fac.nu, fac.ng
    nw, nrow = qp.nw, qp.nrow
    iu, ix, rg, rc = st.positions()
    w, lam = fac.solve(st.x0, np.zeros((K, nu)), np.zeros((K + 1, N)), np.zeros((K, N)),
                       np.zeros((K, ng)), nw, nrow)
    r1, r2, rel, scale = _kkt_residuals(qp, w, lam)
    history = [rel]
    for _ in range(RICCATI_REFINEMENT_STEPS):
        if not np.isfinite(rel) or rel <= 10 * np.finfo(float).eps:
            break
        qx = np.zeros((K + 1, N))
        qx[1:] = -r1[ix]
        dw, dl = fac.solve(np.zeros(N), -r1[iu], qx, -r2[rg], r2[rc], nw, nrow)
        r1n, r2n, reln, _ = _kkt_residuals(qp, w + dw, lam + dl, scale)
        if not reln < rel:
            break
        w, lam, r1, r2, rel = w + dw, lam + dl, r1n, r2n, reln
        history.append(rel)
    t2 = time.perf_counter()
    ok = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(lam)))
    stats = {"success": ok, "return_status": "factorised" if ok else "non-finite solution",
             "iter_count": len(history) - 1, "lam": lam, "kkt_residuals": history}
    return w, stats, t1 - t0, t2 - t1


def _stage_rows(qp):
    """Per stage, (lincon rows, gap rows) in the assembly's order: each stage puts its ng
    lincon rows first and the N gap rows x_{k+1} = F(x_k, u_k) after them."""
    out, row = [], 0
    N = qp.nx[-1]
    for k in range(len(qp.nu) - 1):
        ng = qp.ng[k]
        out.append((np.arange(row, row + ng), np.arange(row + ng, row + ng + N)))
        row += ng + N
    return out


def _gap_rows(qp):
    """Indices of the gap-closing rows in the assembly's row order."""
    stages = _stage_rows(qp)
    return np.concatenate([gap for _, gap in stages]) if stages else np.arange(0)


def _hpipm_rows(qp):
    """Rows reordered to [gap_0, lincon_0, gap_1, lincon_1, ...] as HPIPM's interface expects
    (shooting has no lincon rows, so its order is unchanged)."""
    stages = _stage_rows(qp)
    if not stages:
        return np.arange(qp.nrow)
    return np.concatenate([r for lin, gap in stages for r in (gap, lin)])
