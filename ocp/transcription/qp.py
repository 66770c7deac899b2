"""The transcribed QP and its stage algebra.

Both transcriptions of :mod:`ocp.transcription` produce a linear-quadratic problem
``min 1/2 w'Hw + g'w + c  s.t.  A w = b`` in the stage order HPIPM expects,
[u_0, x_1, u_1, x_2, ...], with xbar(0) eliminated. :class:`StageQP` holds it with its
stage form (:class:`Stages`): per stage type the matrices of
1/2 [x; u]' [[Q, S], [S', R]] [x; u], Cx x + Cu u = 0 and x_{k+1} = Fx x + Fu u, from which
every product with H and A is taken stage by stage (:class:`_StageOps`) without assembling
them. :func:`condensed_type` eliminates a stage type's constraints (u = E x + Z nu), for the
Riccati recursion and for the stage-eliminated QP of the CasADi back end.
"""

from dataclasses import dataclass

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp

from ..errors import NumericalFailure
from ..rounding import pivot_floor

__all__ = ["StageQP", "Stages", "blocks_to_csc", "shooting_hessian", "shooting_gaps",
           "condensed_type", "kkt_residuals"]


@dataclass
class Stages:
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
        from stationarity in u_k; ``back[type]`` = (E, Z, Cu^+) of ``condensed_type``.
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


class StageQP:
    """min 1/2 w'Hw + g'w + c  s.t.  A w = b, with per-stage sizes for HPIPM.

    ``H`` and ``A`` may be given as callables that assemble them: they are then built on
    first use only. A CasADi solver needs them; the Riccati recursion and the checks of a
    stage-form QP use the stage-wise products of :meth:`dot`, whose cost is linear in the
    stages, while assembling a graded mesh of thousands of stages is not
    (docs/benchmarks.md).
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
    """Products with the Hessian and constraint matrix of a stage-form QP (:class:`Stages`),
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


def blocks_to_csc(shape, placements):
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


def shooting_hessian(Gs, N, m):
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


def shooting_gaps(Phis, Gams):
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


def condensed_type(t):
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
        if dr.min() <= pivot_floor(ng, np.abs(Cu).max()):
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


def kkt_residuals(qp, w, lam, scale=None):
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

