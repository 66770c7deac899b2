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
    tr = simulate_centralized(pr, ric.P, sc.xbar0, T, method="eig")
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
        "integrator_status": tr_ivp.status, "modal_status": tr.status,
    }
    return out, ric, cl


PAPER_CHI = 3211.0      # Section 5's printed chi, evaluated for comparison only
PAPER_P_DISTRIBUTED = 15.0


def observer_section(sc, ric, cl, progress=_quiet):
    """Section 4: observer design, chi bound (16), Theorem 3 and the distributed simulation."""
    from ocp.observer import (ObserverDesignError, design_observer, error_matrix,
                              local_rules_similarity_residual, paper_chi_bound,
                              stability_threshold)

    pr = sc.problem
    okeys = ("lambda2", "chi_paper_bound", "chi_used", "observable")
    dkeys = ("p_predicted", "p_simulated", "estimation_error_final", "spectral_abscissa_error")
    obs = not_applicable("", okeys)
    obs["lambda2"] = pr.lambda2
    if not pr.leader_graph.is_connected:
        why = "Assumption 5 fails (leader graph disconnected): no distributed observer is built"
        obs["reason"] = why
        return obs, not_applicable(why, dkeys), None
    if cl is None:
        why = "the centralized loop is not applicable, so there is nothing to distribute"
        obs["reason"] = why
        return obs, not_applicable(why, dkeys), None
    progress("designing the distributed observer")
    try:
        des = design_observer(pr, ric.P)
    except ObserverDesignError as exc:
        obs["reason"] = str(exc)
        obs["observable"] = "not observable" not in str(exc)
        return obs, not_applicable(str(exc), dkeys), None
    single = pr.m == 1   # L_1 = 0: no coupling, W does not depend on chi, (16) is undefined
    bound = None if single else paper_chi_bound(des)
    progress("locating the exact stability threshold of W(chi)")
    thr = stability_threshold(pr, des)
    chi_spec = sc.observer.chi
    if single and chi_spec in ("paper", "threshold"):
        chi, how = 0.0, "a single leader: L_1 = 0, so chi multiplies nothing"
    elif chi_spec == "paper":
        chi, how = bound, "the bound (16) as evaluated here"
    elif chi_spec == "threshold":
        if thr["threshold"] is None:
            obs.update(status="failed", reason=thr["reason"])
            return obs, not_applicable(thr["reason"], dkeys), None
        chi, how = 2.0 * thr["threshold"], "twice the exact stability threshold"
    else:
        chi, how = float(chi_spec), "given in the scenario"
    W = error_matrix(pr, des, chi)
    sa_err = float(np.max(np.linalg.eigvals(W).real))
    obs = {"status": "ok", "lambda2": pr.lambda2, "chi_paper_bound": bound,
           "chi_paper_printed": PAPER_CHI if sc.name.startswith("paper_3x3") else None,
           "chi_used": chi, "chi_choice": how, "observable": des.observable,
           "exact_threshold": thr.get("threshold"), "threshold_intervals": thr.get("intervals"),
           "threshold_monotone": thr.get("monotone"),
           "bound_over_threshold": bound / thr["threshold"] if thr.get("threshold") and bound else None,
           "chi_paper_bound_reason": "a single leader: lambda_2(L_1) = 0, (16) is undefined" if single else None,
           "checks": des.checks}
    if sc.name.startswith("paper_3x3"):
        W_p = error_matrix(pr, des, PAPER_CHI)
        obs["paper_printed_chi_abscissa"] = float(np.max(np.linalg.eigvals(W_p).real))
    if sa_err >= 0:
        why = f"W(chi) is not Hurwitz at chi = {chi:.6g} (spectral abscissa {sa_err:.3e})"
        dist = not_applicable(why, dkeys)
        dist["spectral_abscissa_error"] = sa_err
        return obs, dist, None
    progress(f"simulating the distributed loop ({pr.N * (pr.m + 1)} states, chi = {chi:.4g})")
    run = _distributed_run(sc, des, cl.psi1_hat, cl.slowest_rate, chi, t_final=sc.observer.t_final)
    lim, t, xbar, e_norm, T = run["lim"], run["t"], run["xbar"], run["e_norm"], run["t_final"]
    p_pred, p_sim, sim_status = lim["coefficient"], run["p_simulated"], run["status"]
    e0 = e_norm[0].max()
    g = lim["gradient"]
    lo_, hi_ = sc.observer.low, sc.observer.high
    centre = lim["offset"] + g.sum() * (lo_ + hi_) / 2
    half = np.abs(g).sum() * (hi_ - lo_) / 2
    dist = {"status": "ok", "p_predicted": p_pred, "p_simulated": p_sim,
            "estimation_error_initial": float(e0),
            "estimation_error_final": float(e_norm[-1].max() / e0),
            "spectral_abscissa_error": sa_err, "in_U2": lim["in_U2"], "t_final": T,
            "p_range_over_observer_box": [centre - half, centre + half],
            "observer_box": [lo_, hi_],
            "observer_seed": sc.observer.seed, "simulation_status": sim_status,
            "local_rules_similarity_residual": local_rules_similarity_residual(pr, des, chi),
            "condition_W": float(np.linalg.cond(W)),
            "relative_gap": run["relative_gap"],
            "prediction_relative_accuracy": lim["relative_accuracy"]}
    if sc.name.startswith("paper_3x3"):
        dist["paper_printed_p"] = PAPER_P_DISTRIBUTED
        dist["paper_printed_p_reachable_in_box"] = bool(centre - half <= PAPER_P_DISTRIBUTED
                                                        <= centre + half)
    return obs, dist, {"design": des, "t": t, "xbar": xbar, "errors": e_norm, "chi": chi,
                       "threshold": thr, "psi1_hat": cl.psi1_hat, "slowest_rate": cl.slowest_rate}


#: Relative distance above a design's exact (bisected) threshold from which the Lyapunov
#: chain (:mod:`lmi.chain`) certifies it.
CHAIN_MARGIN = 1e-2

#: The ladder of issue 4 in its order (each rung <= the previous in effective gain), then the
#: Lyapunov chains, each certifying one of its designs from 1.01 x that design's threshold.
CHI_KEYS = ("paper_bound", "lmi_schur", "lmi_fixed_T", "closed_form_fixed_T", "codesign_common",
            "codesign_per_leader", "exact_threshold", "chain_fixed_T", "chain_codesign_common",
            "chain_codesign_per_leader")


def _distributed_run(sc, des, psi1_hat, slowest_rate, chi, T_list=None, t_final=None,
                     n_points=401, cap=2000.0):
    """Theorem 3's limit and the simulated distributed loop for one chi (and its T_j).

    Returns ``{"abscissa": a}`` alone when W(chi) is not Hurwitz (a >= 0), else also the
    limit (``lim``), the simulation (``t``, ``xbar``, ``e_norm``: (time, leader) error norms), ``p_simulated``,
    ``relative_gap``, ``abscissa``, ``t_final`` and ``status``.
    """
    from ocp.observer import distributed_limit, error_matrix, simulate_distributed

    pr = sc.problem
    a = float(np.max(np.linalg.eigvals(error_matrix(pr, des, chi, T_list)).real))
    if not a < 0:
        return {"abscissa": a}
    T = t_final or settle_time(min(-a, slowest_rate), cap=cap)
    lim = distributed_limit(pr, des, psi1_hat, chi, sc.xbar0, sc.observer.xhat0, sc.p0,
                            T_list=T_list)
    t, xbar, err, status = simulate_distributed(pr, des, chi, sc.xbar0, sc.observer.xhat0, T,
                                                n_points, T_list=T_list)
    p_sim = pattern_amplitude(xbar[-1, :pr.n], pr.alpha)
    p_pred = lim["coefficient"]   # x* = alpha, so the amplitude is the coefficient
    return {"abscissa": a, "lim": lim, "t": t, "xbar": xbar, "e_norm": np.linalg.norm(err, axis=2),
            "p_simulated": p_sim, "t_final": T, "status": status,
            "relative_gap": abs(p_sim - p_pred) / abs(p_pred) if p_pred else None}


def _rerun_distributed(sc, octx, chi, T_list):
    """The distributed loop of the observer section re-simulated with a certified chi (and its T_j)."""
    # the simulation is modal (exact at any t), so a chi just above its threshold, with a slow
    # error mode, is followed until it settles instead of being cut at the plotting horizon
    run = _distributed_run(sc, octx["design"], octx["psi1_hat"], octx["slowest_rate"], chi, T_list,
                           n_points=3, cap=np.inf)
    if "lim" not in run:
        return {"converges": False, "reason": f"W(chi) not Hurwitz (abscissa {run['abscissa']:.3e})"}
    e = run["e_norm"]
    gap = run["relative_gap"]
    return {"converges": bool(e[-1].max() <= 1e-8 * e[0].max() and gap is not None and gap <= 1e-6),
            "estimation_error_final": float(e[-1].max() / e[0].max()),
            "p_predicted": run["lim"]["coefficient"], "p_simulated": run["p_simulated"],
            "relative_gap": gap, "t_final": run["t_final"], "simulation_status": run["status"]}


def _chi_not_applicable(reason, sc):
    """The chi section's keys (issue 4 schema) all present, each None, with the reason."""
    out = not_applicable(reason, CHI_KEYS)
    out["lambda2"] = sc.problem.lambda2
    for sub in ("effective_gain", "certified", "seconds"):
        out[sub] = {k: None for k in CHI_KEYS}
    return out


def chi_section(sc, octx, progress=_quiet):
    """The chi ladder of issue 4: bound (16) -> LMI rungs -> co-design -> exact threshold."""
    from lmi.chain import lyapunov_chain
    from lmi.chi import (certified_closed_form_fixed_T, closed_form_fixed_T, codesign, lmi_fixed_T,
                         lmi_schur)
    from ocp.observer import paper_chi_bound, stability_threshold

    if octx is None:
        return _chi_not_applicable("no distributed observer (see observer.reason)", sc)
    pr, des = sc.problem, octx["design"]
    if pr.m == 1:
        return _chi_not_applicable("a single leader: L_1 = 0, so chi multiplies nothing and "
                                   "there is no chi condition to bound or tighten", sc)
    lam_T = float(np.linalg.eigvalsh(des.T).min())
    out = {"lambda2": pr.lambda2}
    chi, eff, cert, secs, why = {}, {}, {}, {}, {}
    t0 = time.perf_counter()
    chi["paper_bound"] = paper_chi_bound(des)
    secs["paper_bound"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    chi["closed_form_fixed_T"] = closed_form_fixed_T(des, pr.N)[0]
    secs["closed_form_fixed_T"] = time.perf_counter() - t0
    thr = octx["threshold"]
    chi["exact_threshold"] = thr.get("threshold")
    secs["exact_threshold"] = None
    for k in ("paper_bound", "closed_form_fixed_T", "exact_threshold"):
        eff[k] = chi[k] / lam_T if chi[k] is not None else None
        cert[k] = None   # closed forms: exact numbers, not solver certificates
        why[k] = "closed form / spectral bisection"
    size = pr.m * pr.N
    limit = int(sc.lmi.get("max_size", 64))
    csolver = sc.lmi.get("codesign_solver", "barrier")
    cd_solver = "barrier" if csolver == "barrier" else "CLARABEL"   # cvxpy's name for it
    lmis = {"lmi_schur": lambda: lmi_schur(pr, des), "lmi_fixed_T": lambda: lmi_fixed_T(pr, des),
            "codesign_common": lambda: codesign(pr, des, per_leader=False, solver=cd_solver),
            "codesign_per_leader": lambda: codesign(pr, des, per_leader=True, solver=cd_solver)}
    thresholds, Ts, tails = {}, {}, {}
    for k, fn in lmis.items():
        if not sc.lmi.get("enabled", True) or (k.startswith("codesign") and not sc.lmi.get("codesign", True)):
            chi[k], eff[k], cert[k], secs[k], why[k] = None, None, False, None, "disabled in [lmi]"
            continue
        # the fixed-T LMI is posed on the (m-1)(n+m) Schur complement and is ~10x cheaper
        # than the others at equal size (benchmarks/lmi_scaling.py), so it may be twice as large
        lim_k = 2 * limit if k == "lmi_fixed_T" else limit
        if size > lim_k:
            chi[k], eff[k], cert[k], secs[k] = None, None, False, None
            why[k] = (f"not attempted: LMI dimension m(n+m) = {size} exceeds the limit {lim_k} set by "
                      f"[lmi] max_size = {limit} (Clarabel's dense PSD block costs ~100 s per rung "
                      "at 112, the barrier co-design ~25 s, measured)")
            continue
        progress(f"LMI {k}")
        r = fn()
        chi[k], eff[k], cert[k], secs[k], why[k] = r.chi, r.effective_gain, r.certified, r.seconds, r.reason
        Ts[k] = r.T_list if k.startswith("codesign") else None
        if r.certified and k.startswith("codesign"):
            th = stability_threshold(pr, des, r.T_list)
            if th.get("threshold"):
                thresholds[k] = {"threshold": th["threshold"], "effective_gain": th["threshold"] * max(
                    np.linalg.eigvalsh(np.linalg.inv(T)).max() for T in r.T_list)}
            tails[k] = (r.chi, th.get("threshold"), r.T_list)
    # the Lyapunov chains: each design certified from 1.01 x its threshold up to a certified tail
    chains = {}
    chain_limit = int(sc.lmi["chain_max_size"])
    for base in ("fixed_T", "codesign_common", "codesign_per_leader"):
        k = "chain_" + base
        chi[k], eff[k], cert[k], secs[k] = None, None, False, None
        if not sc.lmi["chain"]:
            why[k] = "disabled in [lmi]"
            continue
        if size > chain_limit:
            why[k] = (f"not attempted: m(n+m) = {size} exceeds [lmi] chain_max_size = {chain_limit} "
                      "(each link is an eigen-decomposition of W, ~0.01 s at 112)")
            continue
        if base == "fixed_T":   # the paper's T: its tail is the certified closed form of (14)
            tail_fixed = certified_closed_form_fixed_T(pr, des)
            tails[base] = (tail_fixed.chi if tail_fixed.certified else None,
                           thr.get("threshold"), None)
        tail, thr_k, T_list = tails.get(base, (None, None, None))
        if tail is None:
            why[k] = ("no certified tail: the closed form of (14) did not pass its check "
                      f"({tail_fixed.reason})" if base == "fixed_T" else
                      f"no certified {base} LMI to end the chain on")
        elif thr_k is None:
            why[k] = "the design's exact threshold was not found, so there is nowhere to start"
        else:
            progress(f"Lyapunov chain for {base} from {1 + CHAIN_MARGIN:g} x its threshold")
            c = lyapunov_chain(pr, des, thr_k * (1 + CHAIN_MARGIN), tail, T_list,
                               time_budget=sc.lmi["chain_seconds"])
            chi[k], cert[k], secs[k], why[k] = c.chi, c.certified, c.seconds, c.reason
            Ts[k] = T_list
            if c.chi is not None:
                eff[k] = c.chi * max(np.linalg.eigvalsh(np.linalg.inv(T)).max()
                                     for T in (T_list or [des.T]))
            chains[k] = {"start": c.start, "tail": c.tail, "intervals": [list(lk) for lk in c.links],
                         **c.checks, "ratio_to_own_threshold": (c.chi / thr_k if c.chi and thr_k
                                                                else None)}
            if base in thresholds:
                thresholds[base]["chain_chi"] = c.chi
    out.update({k: chi.get(k) for k in CHI_KEYS})
    out["effective_gain"] = {k: eff.get(k) for k in CHI_KEYS}
    out["certified"] = {k: cert.get(k) for k in CHI_KEYS}
    out["seconds"] = {k: secs.get(k) for k in CHI_KEYS}
    out["reason"] = {k: why.get(k) for k in CHI_KEYS}
    out["codesign_thresholds"] = thresholds
    out["chain"] = chains
    out["codesign_solver"] = csolver
    # every certified chi, with the T_j it was certified for, must drive the loop to its limit
    out["rerun"] = {k: _rerun_distributed(sc, octx, chi[k], Ts.get(k)) for k in CHI_KEYS
                    if chi.get(k) is not None and cert.get(k)}
    out["ratio_to_exact_threshold"] = {
        k: (chi[k] / chi["exact_threshold"] if chi.get(k) is not None and chi["exact_threshold"]
            else None)
        for k in CHI_KEYS}
    return out


def run_scenario(sc, sections=SECTIONS, progress=_quiet, refine=True):
    """Run the requested sections of a scenario. Returns (results dict, context dict).

    The context carries the computed objects (Riccati result, closed-loop
    analysis, trajectories) for figures; the dict is what results.json holds.
    """
    t0 = time.perf_counter()
    res = {"scenario": sc.name, "scenario_file": sc.path, "description": sc.description}
    core, ric, cl = core_section(sc, progress)
    res.update(core)
    ctx = {"riccati": ric, "closed_loop": cl}
    if "observer" in sections:
        obs, dist, octx = observer_section(sc, ric, cl, progress)
        res["observer"], res["distributed"] = obs, dist
        ctx["observer"] = octx
    if "chi" in sections:
        res["chi"] = chi_section(sc, ctx.get("observer"), progress)
    if "finite_horizon" in sections:
        if ric is None or not ric.success:
            res["finite_horizon"] = []
            res["optimality"] = not_applicable("no accurate P- to compare against",
                                               ("cost_infinite", "feedback_cost_simulated",
                                                "max_gap_largest_Tf"))
        else:
            from .finite_horizon import finite_horizon_section
            rows, opt = finite_horizon_section(sc, ric, cl, progress, refine=refine)
            c = res.get("centralized", {})
            opt["feedback_cost_simulated"] = c.get("cost_simulated")
            res["finite_horizon"], res["optimality"] = rows, opt
    res["seconds_total"] = time.perf_counter() - t0
    return res, ctx
