"""Direct collocation: the method tag and its transcription.

States are polynomials of degree d on each interval, interpolating x_k and the d
collocation states; v is free at each collocation point; the cost uses the Gauss-type
quadrature on the collocation points. In stage form every interval is alike: the input
u_k = [v_1..v_d, X_1..X_d] and d N collocation rows Cx x_k + Cu u_k = 0 per stage.
"""

from dataclasses import dataclass

import casadi as ca
import numpy as np
import scipy.linalg as sla

from ..errors import InputError
from .qp import StageQP, Stages, blocks_to_csc

__all__ = ["Collocation", "lagrange_basis"]

SCHEMES = ("radau", "legendre")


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

    def transcribe(self, ocp):
        """The QP of ``ocp`` (:class:`ocp.transcription.FiniteHorizonOCP`) by this method."""
        if self.scheme not in SCHEMES:
            raise InputError(f"collocation scheme must be 'radau' or 'legendre', got "
                             f"{self.scheme!r}")
        return collocation_qp(ocp.problem, ocp.xbar0, ocp.Tf, self.intervals, self.degree,
                              self.scheme)


def lagrange_basis(d, scheme):
    """The collocation points tau_1..tau_d of ``scheme`` ("radau" or "legendre") on [0, 1],
    the derivative matrix C[j, r] = L_j'(tau_r) and end values D_j = L_j(1) of the Lagrange
    basis on (0, tau_1, ..., tau_d), and the quadrature weights on the collocation points."""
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
    return tau, C, D, wq


def collocation_stage(pr, h, C, D, wq):
    """The stage type of every interval of length h: u = [v_1..v_d, X_1..X_d], x_k entering
    the collocation rows through C[0, r] and the gap through D[0] (see :func:`lagrange_basis`)."""
    N, m, d = pr.N, pr.m, len(wq)
    nu_k = d * (m + N)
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
    return {"Q": np.zeros((N, N)), "S": np.zeros((N, nu_k)), "R": Ru, "Fx": D[0] * np.eye(N),
            "Fu": Fu, "Cx": Cx, "Cu": Cu}


def collocation_qp(pr, xbar0, Tf, K, d, scheme):
    """The collocation QP of problem (4) from ``xbar0`` on ``K`` uniform intervals of [0, Tf]."""
    N, m = pr.N, pr.m
    h = Tf / K
    tau, C, D, wq = lagrange_basis(d, scheme)
    # stage k variables u_k = [v_{k,1..d}, X_{k,1..d}], then x_{k+1}
    nu_k = d * (m + N)
    nvar = K * (nu_k + N)
    iu = [k * (nu_k + N) for k in range(K)]
    ix = [None] + [k * (nu_k + N) - N for k in range(1, K + 1)]
    vpos = lambda k, r: iu[k] + r * m                   # noqa: E731
    typ = collocation_stage(pr, h, C, D, wq)
    Cx, Cu, Fu, Ru = typ["Cx"], typ["Cu"], typ["Fu"], typ["R"]
    # constraints per stage: d*N collocation rows (Cx x_k + Cu u_k = 0), then the N gap rows
    # (Fx x_k + Fu u_k - x_{k+1} = 0); x_0 = xbar0 moves to the right-hand side
    nrow = K * (d + 1) * N
    first = np.arange(K) * (d + 1) * N
    iu, ixa = np.array(iu), np.array([-1] + ix[1:])
    CF = np.vstack([Cu, Fu])
    CFx = np.vstack([Cx, D[0] * np.eye(N)])
    A = blocks_to_csc((nrow, nvar), [(first, iu, CF), (first[1:], ixa[1:K], CFx),
                                      (first + d * N, ixa[1:], -np.eye(N))])
    b = np.zeros(nrow)
    b[:(d + 1) * N] = -CFx @ xbar0
    H = blocks_to_csc((nvar, nvar), [(iu, iu, Ru)])
    g = np.zeros(nvar)
    stages = Stages(xbar0, [typ], np.zeros(K, dtype=int), iu, ixa, first, first + d * N)

    def unpack(w):
        tu = np.array([(k + tau[r]) * h for k in range(K) for r in range(d)])
        V = np.array([w[vpos(k, r):vpos(k, r) + m] for k in range(K) for r in range(d)])
        X = np.vstack([xbar0] + [w[ix[k]:ix[k] + N] for k in range(1, K + 1)])
        return tu, V, np.arange(K + 1) * h, X

    # HPIPM stage form: gap rows last in each stage; collocation rows are "lincon" (ng)
    return StageQP(H, g, 0.0, A, b, [0] + [N] * K, [nu_k] * K + [0],
                   [d * N] * K + [0], unpack, stages)
