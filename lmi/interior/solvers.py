"""The LMI solver vocabulary and the cvxpy call: which solver runs on which LMI, and why.

Names are lowercase: ``"auto"``, ``"barrier"``, ``"cvxopt"``, ``"clarabel"``, ``"scs"``.
``"auto"`` is the solver the LMI's structure calls for, and the record of a rung names the
solver that ran, never ``"auto"``:

- the one-variable LMIs (Schur (15), fixed T (14)) have a 1 x 1 Newton system, so the
  interior point in one variable (:func:`lmi.interior.scalar_barrier.scalar_lmi_barrier`, one
  Cholesky of the block per step) runs; CVXOPT pays per iteration a few SVD-like passes over
  the block (Nesterov-Todd scaling) and Clarabel factorises the KKT system of the svec'd PSD
  cone, whose dimension is the square of the block size;
- the co-designs have few variables (chi and the T_j) and one large LMI, so an interior
  point on the variables' Newton system (:mod:`lmi.interior.codesign_barrier`) runs, assembled from
  N x N Kronecker blocks; Clarabel works on the svec'd cone instead. Per leader the Newton
  system is the cost (1 + m N (N + 1) / 2 variables), so the primal-dual method
  (:mod:`lmi.interior.primal_dual`), which needs several times fewer Newton systems than the
  barrier method's centrings, runs, and the barrier method after it if it does not
  converge; with a common T the barrier method runs (:func:`codesign_method`).

docs/benchmarks.md measures the choices side by side.
"""

from ocp.errors import InputError
from ocp.settings import DEFAULTS

__all__ = ["SCALAR_LMI_SOLVERS", "CODESIGN_SOLVERS", "resolve_solver", "solve_cvxpy",
           "CVXOPT_OPTIONS", "codesign_method", "OPTIMAL", "CODESIGN_TOL", "MARGIN"]

#: Margin of the strict inequalities as posed to a solver (in each LMI's scaled units).
MARGIN = DEFAULTS.lmi_margin

#: Solvers of the one-variable LMIs.
SCALAR_LMI_SOLVERS = ("auto", "barrier", "cvxopt", "clarabel", "scs")
#: Solvers of the co-design LMIs.
CODESIGN_SOLVERS = ("auto", "primal_dual", "barrier", "clarabel")

#: cvxpy's status of a solved problem (cvxpy.OPTIMAL), the status every solver's success
#: is reported by; cvxpy itself (and scipy.stats under it) is heavy to import, so only the
#: rungs that call it import it.
OPTIMAL = "optimal"

#: The cvxpy solver constant of each solver name.
_CVXPY = {"cvxopt": "CVXOPT", "clarabel": "CLARABEL", "scs": "SCS"}

#: CVXOPT's own gap and feasibility tolerances (1e-7) are kept: the certified chi is the
#: solver's chi inflated by at least 1e-6 (``DEFAULTS.inflation_ladder``), and a tighter
#: tolerance makes CVXOPT stop with a singular KKT system on the Schur LMI.
CVXOPT_OPTIONS = {"max_iters": 100}

#: Clarabel tolerances of the co-design SDPs: the certified chi is the solver's chi inflated
#: by at least 1e-6, so a tighter gap only buys iterations.
CODESIGN_TOL = DEFAULTS.codesign_tol


def resolve_solver(name, allowed=SCALAR_LMI_SOLVERS):
    """The solver that runs for ``name``: ``"auto"`` resolves to ``"barrier"`` for the
    one-variable LMIs and stays ``"auto"`` for the co-designs, whose method depends on the
    co-design (:func:`codesign_method`); any other name of ``allowed`` is itself.

    Raises
    ------
    InputError
        ``name`` is not one of ``allowed``.
    """
    if name not in allowed:
        raise InputError(f"unknown LMI solver {name!r}; choose one of {', '.join(allowed)}")
    if name == "auto" and allowed is not CODESIGN_SOLVERS:
        return "barrier"
    return name


def codesign_method(solver, per_leader):
    """The interior-point methods a co-design runs for ``solver`` (one of
    :data:`CODESIGN_SOLVERS`, not "clarabel"), in order: "auto" per leader is
    ("primal_dual", "barrier"), the second run only if the first does not converge (the
    co-design keeps the lower certified chi of the two); "auto"
    with a common T is ("barrier",); an explicit name is itself alone."""
    if solver != "auto":
        return (solver,)
    return ("primal_dual", "barrier") if per_leader else ("barrier",)


def solve_cvxpy(prob, solver, tol=1e-10):
    """Solve a cvxpy problem with ``solver`` ("cvxopt", "clarabel" or "scs"); returns cvxpy's
    status, or "solver error: ..." (never raises for a solver failure)."""
    import cvxpy as cp
    kw = {"solver": getattr(cp, _CVXPY[solver])}
    if solver == "clarabel":
        kw.update(tol_gap_abs=tol, tol_gap_rel=tol, tol_feas=tol, max_iter=300)
    elif solver == "cvxopt":
        kw.update(CVXOPT_OPTIONS)
    try:
        prob.solve(**kw)
    except cp.error.SolverError as exc:
        return f"solver error: {exc}"
    return prob.status
