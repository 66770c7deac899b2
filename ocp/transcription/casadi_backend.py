"""The CasADi back end of the transcriptions: QP plugins, NLP plugins and a sparse KKT solve.

Every CasADi solver gets the assembled QP of :class:`ocp.transcription.qp.StageQP`; a
conic solver is built once per sparsity pattern and reused (:func:`clear_conic_cache`
forgets them). HPIPM gets the collocation QP with its stage constraints eliminated
(:func:`stage_eliminated`): it treats an equality row as a two-sided inequality with two
slacks, which costs it many more iterations than the eliminated shooting form.
"""


import casadi as ca
import numpy as np
import scipy.sparse as sp

from ocp import clock
from .qp import StageQP, condensed_type, shooting_gaps, shooting_hessian

__all__ = ["QP_SOLVERS", "NLP_SOLVERS", "KKT_SOLVERS", "CASADI_SOLVERS", "DEFAULT_OPTIONS",
           "available_casadi_solvers", "clear_conic_cache", "solve_casadi", "stage_eliminated"]

QP_SOLVERS = ("hpipm", "qpoases", "osqp", "proxqp", "daqp")
NLP_SOLVERS = ("ipopt", "fatrop")
#: Direct solves of the equality-constrained QP's KKT system [[H, A^T], [A, 0]] with a CasADi
#: sparse linear solver (``casadi.Linsol``): exact in one factorisation, no iterations.
KKT_SOLVERS = ("kkt-qr",)
CASADI_SOLVERS = QP_SOLVERS + NLP_SOLVERS + KKT_SOLVERS


def available_casadi_solvers():
    """The CasADi solvers whose plugin loads on this machine."""
    out = [s for s in QP_SOLVERS if ca.has_conic(s)]
    out += [s for s in NLP_SOLVERS if ca.has_nlpsol(s)]
    return out + [s for s in KKT_SOLVERS if ca.has_linsol(s.split("-", 1)[1])]


def _casadi_sparse(M):
    M = sp.csc_matrix(M)
    M.sum_duplicates()
    M.sort_indices()
    return ca.DM(ca.Sparsity(M.shape[0], M.shape[1], M.indptr.tolist(), M.indices.tolist()),
                 M.data.tolist())


#: Tolerances set explicitly for every solver (docs/methods.md says why each).
DEFAULT_OPTIONS = {
    # HPIPM's residual tolerances are absolute: much below 1e-6 it runs to max-iter on these
    # equality-only QPs although its Riccati recursion has the exact point after an iteration
    # or two; the point is verified here anyway (dynamics, stationarity)
    "hpipm": {"error_on_fail": False, "hpipm": {"mode": "robust", "iter_max": 100,
                                                "res_g_max": 1e-6, "res_b_max": 1e-6,
                                                "res_d_max": 1e-6, "res_m_max": 1e-6}},
    "qpoases": {"printLevel": "none", "sparse": True, "error_on_fail": False},
    "osqp": {"error_on_fail": False, "osqp": {"eps_abs": 1e-12, "eps_rel": 1e-12,
                                              "max_iter": 200000, "polish": True,
                                              "verbose": False}},
    "proxqp": {"error_on_fail": False, "proxqp": {"eps_abs": 1e-11, "max_iter": 10000}},
    "daqp": {"error_on_fail": False},
    "ipopt": {"ipopt": {"tol": 1e-12, "print_level": 0, "hessian_constant": "yes",
                        "jac_c_constant": "yes", "jac_d_constant": "yes",
                        "mehrotra_algorithm": "yes", "sb": "yes"}, "print_time": False},
    "fatrop": {"structure_detection": "auto", "print_time": False,
               "fatrop": {"print_level": 0, "tol": 1e-11}},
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


def stage_eliminated(qp):
    """The QP in (x_k, nu_k) with every stage's constraints Cx x_k + Cu u_k = 0 eliminated,
    u_k = E x_k + Z nu_k (``condensed_type``), and the map of its (w, lam) back to ``qp``'s.

    The reduced QP has the shooting form (stage blocks on [x_k, nu_k], gap rows only), so a
    stage-wise solver gets N states and nu - ng inputs per stage and no general constraints,
    instead of nu inputs and ng two-sided equality rows. The gap multipliers are the same
    rows' multipliers; the stage-constraint ones follow from stationarity in u_k,
    mu_k = -(Cu^+)' (S' x_k + R u_k + Fu' lam_k) (:meth:`_Stages.inputs`, as in the Riccati
    recursion).
    """
    st = qp.stages
    red, back = zip(*(condensed_type(t) for t in st.types))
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
    reduced = StageQP(shooting_hessian(Gs, N, nv), g, 0.5 * float(x0 @ Gs[0][:N, :N] @ x0),
                  shooting_gaps(Ar, Br), b, [0] + [N] * K, [nv] * K + [0], [0] * (K + 1), None)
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
#: equality row as a two-sided inequality (two slacks), which costs it iterations and time
#: that the eliminated shooting form does not (docs/benchmarks.md).
ELIMINATE_STAGE_CONSTRAINTS = ("hpipm",)


def solve_casadi(qp, solver, options):
    """Solve ``qp`` with the CasADi solver ``solver`` (one of :data:`CASADI_SOLVERS`).

    Returns (w, stats, setup seconds, solve seconds); ``stats`` is the solver's own, with
    ``lam`` the multipliers of ``qp``'s rows (H w + g + A^T lam = 0).
    """
    if solver in ELIMINATE_STAGE_CONSTRAINTS and qp.stages is not None and any(qp.ng):
        t0 = clock.now()
        reduced, expand = stage_eliminated(qp)
        t1 = clock.now()
        wr, stats, t_setup, t_solve = solve_casadi(reduced, solver, options)
        w, stats["lam"] = expand(wr, stats["lam"])
        stats["stage_constraints"] = "eliminated"
        return w, stats, t_setup + (t1 - t0), t_solve
    if solver in KKT_SOLVERS:
        return _solve_kkt(qp, solver)
    opts = _merge(DEFAULT_OPTIONS.get(solver, {}), options)
    # HPIPM and fatrop want the rows stage by stage, each gap first; fatrop also wants the gaps
    # written x_{k+1} - F(x_k, u_k) (the assembly has F - x_{k+1}): its structure detection
    # rejects any other layout ("Structure mismatch")
    nc = qp.nrow
    perm = _hpipm_rows(qp) if solver in ("hpipm", "fatrop") else np.arange(nc)
    sign = np.ones(nc)
    if solver == "fatrop":
        sign[_gap_rows(qp)] = -1.0
    H = _casadi_sparse(qp.H)
    A, b = _casadi_sparse((sp.diags(sign) @ qp.A)[perm]), (sign * qp.b)[perm]
    solve = _solve_conic if solver in QP_SOLVERS else _solve_nlp
    w, stats, t_setup, t_solve, lam = solve(qp, solver, opts, H, A, b)
    stats["lam"] = np.empty(nc)
    stats["lam"][perm] = lam
    stats["lam"] *= sign
    return w, stats, t_setup, t_solve


def _solve_kkt(qp, solver):
    """[[H, A^T], [A, 0]] [w; lam] = [-g; b] by a CasADi sparse linear solver."""
    n = qp.nw
    t0 = clock.now()
    KKT = _casadi_sparse(sp.bmat([[qp.H, qp.A.T], [qp.A, None]], format="csc"))
    L = ca.Linsol("kkt", solver.split("-", 1)[1], KKT.sparsity())
    t1 = clock.now()
    z = np.array(L.solve(KKT, ca.DM(np.concatenate([-qp.g, qp.b])))).ravel()
    t2 = clock.now()
    ok = bool(np.all(np.isfinite(z)))
    stats = {"success": ok, "return_status": "factorised" if ok else "non-finite solution",
             "iter_count": 0, "lam": z[n:]}
    return z[:n], stats, t1 - t0, t2 - t1


def _solve_conic(qp, solver, opts, H, A, b):
    """A CasADi QP plugin on the rows as given; returns (w, stats, set-up s, solve s, lam_a)."""
    n = qp.nw
    if solver == "hpipm":
        opts = _merge({"N": len(qp.nu) - 1, "nx": qp.nx, "nu": qp.nu, "ng": qp.ng}, opts)
    t0 = clock.now()
    S = _conic(solver, H, A, opts)
    t1 = clock.now()
    sol = S(h=H, g=qp.g, a=A, lba=b, uba=b, lbx=-np.inf * np.ones(n), ubx=np.inf * np.ones(n))
    t2 = clock.now()
    return (np.array(sol["x"]).ravel(), dict(S.stats()), t1 - t0, t2 - t1,
            np.array(sol["lam_a"]).ravel())


def _solve_nlp(qp, solver, opts, H, A, b):
    """A CasADi NLP plugin on the QP written as an NLP; returns as :func:`_solve_conic`."""
    n = qp.nw
    if solver == "fatrop":
        opts = _merge({"equality": [True] * qp.nrow}, opts)
    t0 = clock.now()
    w = ca.MX.sym("w", n)
    f = 0.5 * ca.dot(w, ca.mtimes(H, w)) + ca.dot(ca.DM(qp.g), w)
    S = ca.nlpsol("fh", solver, {"x": w, "f": f, "g": ca.mtimes(A, w)}, opts)
    t1 = clock.now()
    sol = S(x0=np.zeros(n), lbg=b, ubg=b)
    t2 = clock.now()
    return (np.array(sol["x"]).ravel(), dict(S.stats()), t1 - t0, t2 - t1,
            np.array(sol["lam_g"]).ravel())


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

