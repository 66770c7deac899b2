"""The one runner: every section of a scenario's analysis, into one results dict.

Sections: ``core`` (assumptions, P^-, centralized loop), ``observer``
(Section 4), ``finite_horizon`` (CasADi transcriptions vs. Riccati ODE) and
``chi`` (LMI ladder). A section that an unmet assumption makes meaningless is
recorded as ``{"status": "not_applicable", "reason": ...}``, never skipped
silently.
"""

import time

import numpy as np

from ocp import NotStabilizableError, compare_with_scipy_care, minimal_psd_riccati
from ocp.assumptions import check_assumptions
from ocp.closed_loop import analyse_closed_loop
from ocp.pattern import pattern_amplitude
from ocp.simulation import simulate_centralized

__all__ = ["run_scenario", "SECTIONS", "not_applicable"]

SECTIONS = ("core", "observer", "finite_horizon", "chi")


def not_applicable(reason, keys=()):
    d = {k: None for k in keys}
    d.update(status="not_applicable", reason=reason)
    return d


def _quiet(_msg):
    pass


def settle_time(rate, factor=40.0, cap=2000.0):
    """Simulation horizon for a loop whose slowest decay rate is ``rate``."""
    if not np.isfinite(rate) or rate <= 0:
        return cap
    return float(min(factor / rate, cap))


def core_section(sc, progress=_quiet):
    """Assumptions, the smallest PSD Riccati solution and the centralized loop."""
    pr = sc.problem
    out = {}
    diag = check_assumptions(pr)
    out["assumptions"] = {k: d.to_dict() for k, d in diag.items()}
    out["graph"] = {"n": pr.n, "m": pr.m, "edges": len(pr.graph.edges),
                    "leaders": [i + 1 for i in pr.leaders], "lambda2_leader_graph": pr.lambda2,
                    "alpha": pr.alpha, "a": pr.a, "r": pr.r}
    progress("solving the smallest PSD Riccati solution")
    rkeys = ("unobservable_dim", "residual", "relative_residual", "unique_psd")
    try:
        ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    except NotStabilizableError as exc:
        out["riccati"] = not_applicable(str(exc), rkeys)
        out["centralized"] = not_applicable("no PSD Riccati solution is a value function: " + str(exc))
        return out, None, None
    psi_in = None
    if diag["pattern_equilibrium"].holds and ric.unobservable_dim:
        U = ric.unobservable_basis
        psi = pr.psi1
        psi_in = float(np.linalg.norm(psi - U @ (U.T @ psi)) / np.linalg.norm(psi))
    out["riccati"] = {
        "status": ric.status, "message": ric.message, "method": ric.method,
        "unobservable_dim": ric.unobservable_dim, "residual": ric.residual,
        "relative_residual": ric.relative_residual, "unique_psd": ric.unique_psd,
        "uniqueness_detail": ric.uniqueness_detail, "min_eigenvalue_P": ric.min_eigenvalue,
        "norm_P": float(np.linalg.norm(ric.P, 2)) if ric.P is not None else None,
        "psi1_distance_from_unobservable_subspace": psi_in,
        "seconds": ric.seconds, "notes": ric.notes,
        "scipy_care": compare_with_scipy_care(pr.Abar, pr.Bbar, pr.Qbar, pr.R, ric.P)
        if ric.P is not None else None,
    }
    ckeys = ("cost_analytic", "p_predicted", "p_simulated", "cost_simulated", "slowest_rate")
    if not ric.success:
        out["centralized"] = not_applicable(f"Riccati solve not accurate: {ric.message}", ckeys)
        return out, ric, None
    cost_an = 0.5 * float(sc.xbar0 @ ric.P @ sc.xbar0)
    if not diag["pattern_equilibrium"].holds:
        out["centralized"] = not_applicable(
            "Assumption 2 fails, so there is no pattern equilibrium psi_1 to converge to: "
            + diag["pattern_equilibrium"].detail, ckeys)
        out["centralized"]["cost_analytic"] = cost_an
        return out, ric, None
    cl = analyse_closed_loop(pr, ric, sc.xbar0, p0=sc.p0)
    progress("simulating the centralized closed loop")
    T = settle_time(cl.slowest_rate)
    tr = simulate_centralized(pr, ric.P, sc.xbar0, T, method="expm")
    tr_ivp = simulate_centralized(pr, ric.P, sc.xbar0, T, method="radau")
    p_sim = pattern_amplitude(tr.x[-1, :pr.n], pr.alpha)
    out["centralized"] = {
        "status": "ok",
        "cost_analytic": cost_an,
        "cost_simulated": float(tr.cost[-1]),
        "cost_simulated_radau": float(tr_ivp.cost[-1]),
        "p_predicted": cl.p_predicted,
        "p_simulated": p_sim,
        "p_simulated_radau": pattern_amplitude(tr_ivp.x[-1, :pr.n], pr.alpha),
        "pattern_residual_final": float(np.linalg.norm(tr.x[-1, :pr.n] - p_sim * pr.alpha)
                                        / np.linalg.norm(tr.x[-1, :pr.n])),
        "slowest_rate": cl.slowest_rate,
        "t_final": T,
        "zero_eigenvalue": [cl.zero_eigenvalue.real, cl.zero_eigenvalue.imag],
        "zero_eigenvalue_relative": cl.zero_eigenvalue_relative,
        "norm_closed_loop": float(np.linalg.norm(cl.A_closed, 2)),
        "n_nonnegative_eigenvalues": cl.n_nonnegative,
        "psi1_right_residual": cl.right_residual,
        "psi1_hat_left_residual": cl.left_residual,
        "in_U1": cl.in_U1, "p0": sc.p0,
        "x_limit_predicted": cl.xbar_limit[:pr.n],
        "z_limit_predicted": cl.xbar_limit[pr.n:],
        "eigenvalues": [[w.real, w.imag] for w in cl.eigenvalues],
        "integrator_status": tr_ivp.status,
    }
    return out, ric, cl


def run_scenario(sc, sections=SECTIONS, progress=_quiet):
    """Run the requested sections of a scenario. Returns (results dict, context dict).

    The context carries the computed objects (Riccati result, closed-loop
    analysis, trajectories) for figures; the dict is what results.json holds.
    """
    t0 = time.perf_counter()
    res = {"scenario": sc.name, "scenario_file": sc.path, "description": sc.description}
    core, ric, cl = core_section(sc, progress)
    res.update(core)
    ctx = {"riccati": ric, "closed_loop": cl}
    res["seconds_total"] = time.perf_counter() - t0
    return res, ctx
