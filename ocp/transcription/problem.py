"""The finite-horizon problem (4) on [0, T_f], kept apart from its transcription.

:class:`FiniteHorizonOCP` is the problem; a method tag (:class:`MultipleShooting`,
:class:`Collocation`) owns its transcription; ``solve`` hands the transcribed QP to a
solver and verifies the returned point against the transcribed dynamics and the KKT
stationarity, whatever the solver says: a point violating them is a failed row, never a
number.
"""

from dataclasses import dataclass, field

import numpy as np

from ocp import clock
from ..errors import InputError
from ..settings import DEFAULTS
from .casadi_backend import (CASADI_SOLVERS,
                             available_casadi_solvers, solve_casadi)
from .riccati_kkt import RECURSION_SOLVERS, solve_riccati

__all__ = ["FiniteHorizonOCP", "FiniteHorizonResult", "ALL_SOLVERS", "available_solvers",
           "solve_qp"]

ALL_SOLVERS = CASADI_SOLVERS + RECURSION_SOLVERS

#: Relative violation of the transcribed dynamics above which a point is rejected.
DYNAMICS_TOL = DEFAULTS.dynamics_tol
#: Relative KKT stationarity residual |Hw + g + A'lam| above which a point is rejected.
STATIONARITY_TOL = DEFAULTS.stationarity_tol


def available_solvers():
    """Solvers whose CasADi plugin loads on this machine, and the numpy recursion (always)."""
    return available_casadi_solvers() + list(RECURSION_SOLVERS)


def solve_qp(qp, solver, options):
    """(w, stats, set-up seconds, solve seconds) of ``qp`` by ``solver``, unverified."""
    if solver in RECURSION_SOLVERS:
        if options:
            raise InputError(f"solver 'riccati' takes no options, got {sorted(options)}")
        return solve_riccati(qp)
    return solve_casadi(qp, solver, options)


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



class FiniteHorizonOCP:
    """Problem (4) on [0, Tf] from xbar0, with free end state (no terminal cost)::

        fh = FiniteHorizonOCP(problem, xbar0, Tf)
        res = fh.solve(MultipleShooting(intervals=400), solver="hpipm")
    """

    def __init__(self, problem, xbar0, Tf):
        if not Tf > 0:
            raise InputError(f"Tf must be positive, got {Tf}")
        self.problem = problem
        self.xbar0 = np.asarray(xbar0, dtype=float)
        if self.xbar0.shape != (problem.N,):
            raise InputError(f"xbar0 must have {problem.N} entries")
        self.Tf = float(Tf)

    def transcribe(self, method):
        """The QP of ``method`` (:class:`MultipleShooting` or :class:`Collocation`)."""
        if not callable(getattr(method, "transcribe", None)):
            raise InputError(f"unknown transcription {method!r}; use MultipleShooting(...) "
                             "or Collocation(...)")
        return method.transcribe(self)

    def solve(self, method, solver="hpipm", options=None):
        """Transcribe with ``method``, solve with ``solver`` and verify the point
        (:class:`FiniteHorizonResult`)."""
        if solver not in ALL_SOLVERS:
            raise InputError(f"unknown solver {solver!r}; choose one of "
                             f"{', '.join(ALL_SOLVERS)}")
        t0 = clock.now()
        qp = self.transcribe(method)
        name, K = method.name, method.intervals
        try:
            w, stats, t_setup, t_solve = solve_qp(qp, solver, options or {})
        except RuntimeError as exc:
            return FiniteHorizonResult(name, solver, K, f"failed: {exc}".splitlines()[0][:300],
                                       "exception", None,
                                       seconds_setup=clock.now() - t0)
        sstat = str(stats.get("return_status", stats.get("success")))
        cost, viol, stat_res = _point_checks(qp, w, stats["lam"])
        status = _verdict(bool(stats.get("success", False)), sstat, viol, stat_res)
        tu, V, tx, X = qp.unpack(w)
        return FiniteHorizonResult(name, solver, K, status, sstat,
                                   cost if status == "solved" else None,
                                   tu, V, tx, X, viol, t_setup, t_solve, stats.get("iter_count"),
                                   {"candidate_cost": cost, "stationarity": stat_res,
                                    "grid": getattr(method, "grid", None),
                                    "kkt_residuals": stats.get("kkt_residuals")})


def _point_checks(qp, w, lam):
    """(cost, relative dynamics violation, relative stationarity residual) of (w, lam)."""
    viol = float(np.abs(qp.dot("A", w) - qp.b).max() / max(1.0, np.abs(qp.b).max()))
    Hw = qp.dot("H", w)
    cost = float(0.5 * w @ Hw + qp.g @ w + qp.c)
    grad = Hw + qp.g
    stat_res = float(np.abs(grad + qp.dot("AT", lam)).max()
                     / max(np.abs(grad).max(), np.abs(qp.g).max(), 1e-300))
    return cost, viol, stat_res


def _verdict(ok, sstat, viol, stat_res):
    """"solved", or why the point is a failed row."""
    if not ok:
        return f"failed: solver reported {sstat}"
    if not np.isfinite(viol) or viol > DYNAMICS_TOL:
        return f"failed: point violates the dynamics by {viol:.1e} (solver said {sstat})"
    if not np.isfinite(stat_res) or stat_res > STATIONARITY_TOL:
        return f"failed: stationarity residual {stat_res:.1e} (solver said {sstat})"
    return "solved"
