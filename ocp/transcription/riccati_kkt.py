"""The transcription's KKT system factorised stage by stage by the backward Riccati recursion.

This is the factorisation HPIPM runs inside its iterations, here in numpy and exact:
O(K (N+m)^3) time, O(K N^2) memory, no CasADi set-up. Not a CasADi plugin; its point is
verified like every solver's.
"""


import numpy as np
from scipy.linalg.lapack import dpotrf as _potrf, dpotrs as _potrs

from ocp import clock
from ..errors import NumericalFailure
from ..settings import DEFAULTS
from .qp import condensed_type, kkt_residuals

__all__ = ["RECURSION_SOLVERS", "RiccatiFactor", "solve_riccati"]

RECURSION_SOLVERS = ("riccati",)


#: Iterative refinement of the recursion's KKT solution: at most this many correction
#: solves, each reusing the factorisation. Where |P-| is large one pass leaves a
#: componentwise KKT residual far above eps; a correction or two bring it down to eps.
RICCATI_REFINEMENT_STEPS = DEFAULTS.riccati_refinement_steps


class RiccatiFactor:
    """The backward Riccati factorisation of a stage-form KKT system (see ``solve_riccati``).

    Every stage must have the same input and stage-constraint sizes (true of both
    transcriptions). Per stage it keeps P_{k+1}, the gain K_k, the reduced Hessian M_k and
    the closed loop A_k - B_k K_k, so that a solve is one matrix-vector product per stage
    in sequence and batched products otherwise.
    """

    def __init__(self, st):
        self.st = st
        self.red, self.back = zip(*(condensed_type(t) for t in st.types))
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
            # LAPACK directly: at these sizes scipy's cho_factor/cho_solve wrappers cost more
            # than the factorisation
            cf, info = _potrf(M, lower=False, clean=True)
            if info != 0 or not np.all(np.isfinite(cf)):
                raise NumericalFailure(f"Riccati recursion: the reduced Hessian of stage {k} is "
                                       f"not positive definite (LAPACK potrf info {info})")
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


def solve_riccati(qp):
    """The transcription's KKT system solved exactly by the backward Riccati recursion.

    Stage constraints are eliminated first (``condensed_type``). With P_K = 0 and,
    per stage, the reduced matrices (A, B, Q, S, R): M = R + B'PB,
    K = M^{-1}(S' + B'PA), P <- Q + A'PA - (S' + B'PA)'K. The forward pass gives
    nu_k = -K_k x_k; the gap multipliers are the costates lambda_k = grad V_{k+1}(x_{k+1}),
    the stage-constraint multipliers follow from stationarity in u by least squares.
    Then up to ``RICCATI_REFINEMENT_STEPS`` rounds of iterative refinement: the KKT
    residual is solved for a correction with the same factorisation, kept while the
    componentwise residual shrinks. Returns what
    :func:`ocp.transcription.casadi_backend.solve_casadi` does.

    Examples
    --------
    Through :meth:`ocp.transcription.FiniteHorizonOCP.solve`, against CasADi's sparse QR on
    the same KKT system:

    >>> import numpy as np
    >>> from ocp import PatternProblem, edge_graph
    >>> from ocp.transcription import FiniteHorizonOCP, MultipleShooting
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
    t0 = clock.now()
    fac = RiccatiFactor(st)
    t1 = clock.now()
    K, N, nu, ng = fac.K, fac.N, fac.nu, fac.ng
    nw, nrow = qp.nw, qp.nrow
    iu, ix, rg, rc = st.positions()
    w, lam = fac.solve(st.x0, np.zeros((K, nu)), np.zeros((K + 1, N)), np.zeros((K, N)),
                       np.zeros((K, ng)), nw, nrow)
    r1, r2, rel, scale = kkt_residuals(qp, w, lam)
    history = [rel]
    for _ in range(RICCATI_REFINEMENT_STEPS):
        if not np.isfinite(rel) or rel <= 10 * np.finfo(float).eps:
            break
        qx = np.zeros((K + 1, N))
        qx[1:] = -r1[ix]
        dw, dl = fac.solve(np.zeros(N), -r1[iu], qx, -r2[rg], r2[rc], nw, nrow)
        r1n, r2n, reln, _ = kkt_residuals(qp, w + dw, lam + dl, scale)
        if not reln < rel:
            break
        w, lam, r1, r2, rel = w + dw, lam + dl, r1n, r2n, reln
        history.append(rel)
    t2 = clock.now()
    ok = bool(np.all(np.isfinite(w)) and np.all(np.isfinite(lam)))
    stats = {"success": ok, "return_status": "factorised" if ok else "non-finite solution",
             "iter_count": len(history) - 1, "lam": lam, "kkt_residuals": history}
    return w, stats, t1 - t0, t2 - t1

