"""Direct multiple shooting with exact zero-order hold: the method tag and its transcription.

On every interval the dynamics and the stage cost are integrated exactly (Van Loan's block
exponential), so the only approximation is the piecewise-constant v. The QP's stage k
block on [x_k, u_k] is the Van Loan cost matrix itself.
"""

from dataclasses import dataclass

import numpy as np

from ..errors import InputError
from ..simulation import van_loan_cost
from .qp import StageQP, Stages, shooting_gaps, shooting_hessian

__all__ = ["MultipleShooting", "equidistributed_grid"]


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

    def transcribe(self, ocp):
        """The QP of ``ocp`` (:class:`ocp.transcription.FiniteHorizonOCP`) on this mesh."""
        return shooting_qp(ocp.problem, ocp.xbar0, self.breakpoints(ocp.Tf))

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


def shooting_qp(pr, xbar0, tk):
    """The shooting QP of problem (4) from ``xbar0`` on the mesh ``tk``."""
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
    g[:m] = Gs[0][:N, N:].T @ xbar0
    c = 0.5 * float(xbar0 @ Gs[0][:N, :N] @ xbar0)
    gap = np.arange(K) * N
    b = np.zeros(K * N)
    b[:N] = -Phis[0] @ xbar0

    def unpack(w):
        V = np.array([w[iu[k]:iu[k] + m] for k in range(K)])
        X = np.vstack([xbar0] + [w[ix[k]:ix[k] + N] for k in range(1, K + 1)])
        return tk[:-1].copy(), V, tk.copy(), X

    types = [{"Q": G[:N, :N], "S": G[:N, N:], "R": G[N:, N:], "Fx": P[:N, :N], "Fu": P[:N, N:],
              "Cx": np.zeros((0, N)), "Cu": np.zeros((0, m))} for P, G in PhiG]
    stages = Stages(xbar0, types, np.asarray(inv).ravel(), iu, ix, gap, gap)
    qp = StageQP(lambda: shooting_hessian(Gs, N, m), g, c, lambda: shooting_gaps(Phis, Gams),
             b, [0] + [N] * K, [m] * K + [0], [0] * (K + 1), unpack, stages)
    qp.Phis, qp.Gams = Phis, Gams
    return qp
