"""The analysis sections of a run: each takes the scenario and the upstream records.

``core`` (assumptions, P^-, centralized loop), ``observer`` (Section 4 and the
distributed loop), ``chi`` (the chi ladder) and ``finite_horizon``
(transcriptions against the Riccati ODE). Each returns a frozen record of
:mod:`scenarios.records`; the mathematics lives in :mod:`ocp` and :mod:`lmi`.
A section that an unmet assumption makes meaningless returns a record with
``status = "not_applicable"`` and the reason, never nothing.
"""

import dataclasses
import functools

import numpy as np

from lmi.chains.bracket import (bracket_attempted, bracket_of_ends, proven_bracket_end,
                                proven_threshold_bracket, stable_above)
from lmi.ladder import ChiLadder, chi_ladder, ladder_memory_bytes
from ocp import clock
from ocp import NotStabilizableError, compare_with_scipy_care, minimal_psd_riccati
from ocp.assumptions import check_assumptions
from ocp.closed_loop import analyse_closed_loop
from ocp.errors import NotObservableError, NumericalFailure
from ocp.linalg import eigenvalue_level, spectral_abscissa
from ocp.observer import (DistributedContext, ObserverDesignError, amplitude_range,
                          certified_rerun, choose_chi, design_observer, distributed_run,
                          error_matrix, local_rules_similarity_residual, paper_chi_bound,
                          stability_threshold, threshold_survey, with_survey, ThresholdStatus)
from ocp.optimality import (HorizonStudy, Optimality, finite_horizon_study, horizon_part,
                            unrefined_max_intervals)
from ocp.pattern import pattern_amplitude
from ocp.resources import (horizon_intervals_within, horizon_memory_bytes, memory_refusal,
                           observer_memory_bytes)
from ocp.simulation import centralized_endpoint, settle_time, simulate_centralized

from .records import (CentralizedRecord, CoreResult, DistributedRecord, GraphSummary,
                      ObserverRecord, ObserverResult, RiccatiRecord)

__all__ = ["core_section", "observer_section", "settle_observer", "chi_section",
           "finite_horizon_section", "finite_horizon_tasks", "finite_horizon_of", "no_progress"]

#: Longest window of the centralized trajectory figure, in units of 1 / slowest rate.
FIGURE_WINDOW = 15.0


def no_progress(_msg):
    """The progress callback that says nothing."""


def _graph_summary(pr):
    return GraphSummary(pr.n, pr.m, len(pr.graph.edges), [i + 1 for i in pr.leaders],
                        pr.lambda2, pr.alpha, pr.a, pr.r)


def _riccati_record(pr, ric, holds_a2):
    psi_in = None
    if holds_a2 and ric.unobservable_dim:
        U, psi = ric.unobservable_basis, pr.psi1
        psi_in = float(np.linalg.norm(psi - U @ (U.T @ psi)) / np.linalg.norm(psi))
    scipy_care = (compare_with_scipy_care(pr.Abar, pr.Bbar, pr.Qbar, pr.R, ric.P)
                  if ric.P is not None else None)
    return RiccatiRecord(
        status=ric.status, message=ric.message, method=ric.method,
        unobservable_dim=ric.unobservable_dim, residual=ric.residual,
        relative_residual=ric.relative_residual, unique_psd=ric.unique_psd,
        uniqueness_detail=ric.uniqueness_detail, min_eigenvalue_P=ric.min_eigenvalue,
        norm_P=float(np.linalg.norm(ric.P, 2)) if ric.P is not None else None,
        psi1_distance_from_unobservable_subspace=psi_in, seconds=ric.seconds, notes=ric.notes,
        scipy_care=scipy_care, condition_estimate=ric.condition, rank_decision=ric.rank_decision)


def _relative(a, b):
    return float(abs(a - b) / max(abs(a), abs(b), np.finfo(float).tiny))


def _centralized_record(sc, ric, cl, progress):
    pr = sc.problem
    progress("simulating the centralized closed loop")
    T = settle_time(cl.slowest_rate)
    t0 = clock.now()
    tr = simulate_centralized(pr, ric.P, sc.xbar0, T, method="eig")
    simulation_seconds = clock.now() - t0
    # the cross-check: x(T) and the cost by one block exponential, independent of the modal
    # solution's eigenvectors and of a fixed, small cost
    t0 = clock.now()
    end = centralized_endpoint(pr, ric.P, sc.xbar0, T)
    check_seconds = clock.now() - t0
    p_sim = pattern_amplitude(tr.x[-1, :pr.n], pr.alpha)
    p_end = pattern_amplitude(end.x[:pr.n], pr.alpha)
    check = {"method": end.method, "status": end.status, "matrix_products": end.products,
             "steps": end.steps,
             "cost_relative_difference": _relative(end.cost, float(tr.cost[-1])),
             "p_relative_difference": _relative(p_end, p_sim)}
    rec = CentralizedRecord(
        "ok", None,
        cost_analytic=0.5 * float(sc.xbar0 @ ric.P @ sc.xbar0),
        cost_simulated=float(tr.cost[-1]),
        cost_simulated_expm=end.cost,
        p_predicted=cl.p_predicted,
        p_simulated=p_sim,
        p_simulated_expm=p_end,
        cross_check=check, seconds_cross_check=check_seconds,
        seconds_simulation=simulation_seconds,
        pattern_residual_final=float(np.linalg.norm(tr.x[-1, :pr.n] - p_sim * pr.alpha)
                                     / np.linalg.norm(tr.x[-1, :pr.n])),
        slowest_rate=cl.slowest_rate, t_final=T,
        zero_eigenvalue=[cl.zero_eigenvalue.real, cl.zero_eigenvalue.imag],
        zero_eigenvalue_relative=cl.zero_eigenvalue_relative,
        norm_closed_loop=float(np.linalg.norm(cl.A_closed, 2)),
        n_nonnegative_eigenvalues=cl.n_nonnegative,
        psi1_right_residual=cl.right_residual, psi1_hat_left_residual=cl.left_residual,
        in_U1=cl.in_U1, p0=sc.p0,
        x_limit_predicted=cl.xbar_limit[:pr.n], z_limit_predicted=cl.xbar_limit[pr.n:],
        eigenvalues=[[w.real, w.imag] for w in cl.eigenvalues],
        modal_status=tr.status, zero_modes=cl.zero_modes,
        zero_eigenvalue_semisimple=cl.semisimple, limit_pattern_residual=cl.limit_pattern_residual)
    # the figure's window: the modal solution is exact at any t, so this is no new simulation
    Tw = min(T, FIGURE_WINDOW / cl.slowest_rate) if cl.slowest_rate > 0 else T
    fig = simulate_centralized(pr, ric.P, sc.xbar0, Tw, n_points=600, method="eig")
    return rec, {"t": fig.t, "x": fig.x}


def core_section(sc, progress=no_progress):
    """Assumptions 1-5, the smallest PSD Riccati solution P^- (Lemma 2) and the centralized
    loop (Lemma 3, Theorem 1)."""
    pr = sc.problem
    diag = check_assumptions(pr)
    assumptions = {k: d.to_dict() for k, d in diag.items()}
    graph = _graph_summary(pr)
    progress("solving the smallest PSD Riccati solution")
    try:
        ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    except NotStabilizableError as exc:
        return CoreResult(assumptions, graph, RiccatiRecord("not_applicable", str(exc)),
                          CentralizedRecord("not_applicable", "no PSD Riccati solution is a "
                                            "value function: " + str(exc)))
    a2 = diag["pattern_equilibrium"]
    riccati = _riccati_record(pr, ric, a2.holds)
    if not ric.success:
        return CoreResult(assumptions, graph, riccati, CentralizedRecord(
            "not_applicable", f"Riccati solve not accurate: {ric.message}"), ric)
    if not a2.holds:
        return CoreResult(assumptions, graph, riccati, CentralizedRecord(
            "not_applicable", "Assumption 2 fails, so there is no pattern equilibrium psi_1 to "
            "converge to: " + a2.detail, cost_analytic=0.5 * float(sc.xbar0 @ ric.P @ sc.xbar0)),
            ric)
    cl = analyse_closed_loop(pr, ric, sc.xbar0, p0=sc.p0)
    if not cl.slowest_rate > 0 or not cl.semisimple:
        return CoreResult(assumptions, graph, riccati, _unsettled_record(sc, ric, cl), ric, cl)
    centralized, traj = _centralized_record(sc, ric, cl, progress)
    return CoreResult(assumptions, graph, riccati, centralized, ric, cl, traj)


def _unsettled_record(sc, ric, cl):
    """A closed loop with a growing or defective mode has no limit: its spectrum, no simulation."""
    if not cl.semisimple:
        why = (f"the zero eigenvalue of the closed loop is defective ({cl.zero_modes} zero "
               "modes, fewer eigenvectors): the state drifts, there is no limit")
    else:
        grow = [w for w in cl.eigenvalues if abs(w) > 1e-9 * np.linalg.norm(cl.A_closed, 2)
                and w.real >= 0]
        why = (f"the closed loop has {len(grow)} non-zero eigenvalue(s) with Re >= 0 (largest "
               f"Re {max(w.real for w in grow):.4g}): modes that the cost does not see and P- "
               "leaves unstable (Assumption 3's observability fails), so it does not settle")
    return CentralizedRecord(
        "not_applicable", why, cost_analytic=0.5 * float(sc.xbar0 @ ric.P @ sc.xbar0),
        slowest_rate=cl.slowest_rate, zero_eigenvalue=[cl.zero_eigenvalue.real,
                                                       cl.zero_eigenvalue.imag],
        zero_eigenvalue_relative=cl.zero_eigenvalue_relative,
        norm_closed_loop=float(np.linalg.norm(cl.A_closed, 2)),
        n_nonnegative_eigenvalues=cl.n_nonnegative, p0=sc.p0,
        eigenvalues=[[w.real, w.imag] for w in cl.eigenvalues], zero_modes=cl.zero_modes,
        zero_eigenvalue_semisimple=cl.semisimple)


def _observer_not_applicable(lambda2, reason, status="not_applicable", observable=None,
                             distributed_extra=None):
    return ObserverResult(ObserverRecord(status, reason, lambda2, observable=observable),
                          DistributedRecord("not_applicable", reason, **(distributed_extra or {})))


def observer_section(sc, core, progress=no_progress, executor=None):
    """Section 4: observer design, the bound (16), the exact threshold of W^(chi), Theorem 3
    and the simulated distributed loop.

    ``executor.submit(fn, *args)``, when given, runs each end of the threshold's bracket proof
    elsewhere and returns a future: the result then carries the two as ``pending_proof`` until
    :func:`settle_observer` puts it into the record; the chi ladder needs only the design
    and the threshold, so it can run meanwhile."""
    pr = sc.problem
    if not pr.leader_graph.is_connected:
        return _observer_not_applicable(pr.lambda2, "Assumption 5 fails (leader graph "
                                        "disconnected): no distributed observer is built")
    cl = core.closed_loop
    if cl is None or core.centralized.status != "ok":
        return _observer_not_applicable(pr.lambda2, "the centralized loop is not applicable, so "
                                        "there is nothing to distribute")
    if cl.zero_modes > 1:
        return _observer_not_applicable(pr.lambda2, (
            f"the centralized loop has {cl.zero_modes} zero modes, not Lemma 3's one, so "
            "Theorem 3's limit (psi_hat unique) does not apply"))
    return _observer_of_design(sc, core, progress, executor)


def settle_observer(sc, result, chi=None, progress=no_progress):
    """The observer section's ``result`` with its bracket proof, if that ran elsewhere,
    collected into its record (the same record as when it runs in place), and the proof's
    upper end carried to a ray: every chi >= hi proven Hurwitz
    (:func:`lmi.chains.bracket.stable_above`), by the chi ladder's chain for the paper's T
    where ``chi`` holds one."""
    if result is None or result.design is None:
        return result
    thr, fields = result.threshold, {}
    proof = result.observer.threshold_bracket_proof
    if result.pending_survey is not None:
        thr = with_survey(thr, result.pending_survey.result())
        fields.update(threshold_intervals=thr.intervals, threshold_monotone=thr.monotone)
    if result.pending_proof is not None:
        hi, lo = (end.result() for end in result.pending_proof)
        proof = bracket_of_ends(thr.threshold, hi, lo)
    if proof is not None and proof["proven"] and "stable_above_hi" not in proof:
        progress("proving W(chi) Hurwitz for every chi above the bracket's upper end")
        proof = {**proof, "stable_above_hi": stable_above(
            sc.problem, result.design, proof["bracket"][1], _paper_chain(chi))}
    if proof is not None:
        fields.update(_bracket_fields(thr, proof))
    return dataclasses.replace(result, observer=dataclasses.replace(result.observer, **fields),
                               threshold=thr, pending_proof=None, pending_survey=None)


def _paper_chain(chi):
    """(chi_a, by) of the chi ladder's certified chain for the paper's T (every chi >= chi_a
    proven), or None."""
    if chi is None or not chi.computed:
        return None
    r = chi.rung("chain_fixed_T")
    if not r.certified or r.chi is None:
        return None
    return r.chi, "the chi ladder's chain_fixed_T (its links and its tail)"


def observer_estimate(problem):
    """The observer section's memory estimate (:func:`ocp.resources.observer_memory_bytes`),
    with its bracket proof where that is attempted."""
    return observer_memory_bytes(problem, proof=bracket_attempted(problem))


def _observer_of_design(sc, core, progress, executor=None):
    """The observer section once its assumptions hold: the memory check, the design, the
    threshold and its proof, and the distributed loop."""
    pr, ref = sc.problem, sc.reference
    refused = memory_refusal("observer", observer_estimate(pr))
    if refused:
        return _observer_not_applicable(pr.lambda2, refused, status="refused")
    progress("designing the distributed observer")
    try:
        des = design_observer(pr, core.solution.P)
    except NotObservableError as exc:
        return _observer_not_applicable(pr.lambda2, str(exc), observable=False)
    except ObserverDesignError as exc:
        return _observer_not_applicable(pr.lambda2, str(exc), observable=True)
    single = pr.m == 1   # L_1 = 0: no coupling, W does not depend on chi, (16) is undefined
    bound = None if single else paper_chi_bound(des)
    progress("locating the exact stability threshold of W(chi)")
    thr = _located_threshold(pr, des)
    thr, survey = _survey_below(pr, des, thr, progress, executor)
    proof, pending = _bracket_proof(pr, des, thr, progress, executor)
    chi, how = choose_chi(sc.observer.chi, bound, thr, single)
    if chi is None:
        return ObserverResult(ObserverRecord(
            "failed", how, pr.lambda2, chi_paper_bound=bound, chi_paper_printed=ref.chi,
            observable=des.observable, threshold_status=thr.status.value,
            threshold_bracket=thr.bracket), DistributedRecord("not_applicable", how),
            None, thr, pending_proof=pending, pending_survey=survey)
    W = error_matrix(pr, des, chi)
    w_err = np.linalg.eigvals(W)
    sa_err = float(np.max(w_err.real))      # = spectral_abscissa(W)
    obs = ObserverRecord(
        status="ok", lambda2=pr.lambda2, chi_paper_bound=bound, chi_paper_printed=ref.chi,
        chi_used=chi, chi_choice=how, observable=des.observable,
        exact_threshold=thr.threshold, threshold_intervals=thr.intervals,
        threshold_monotone=thr.monotone,
        bound_over_threshold=bound / thr.threshold if thr.threshold and bound else None,
        chi_paper_bound_reason=("a single leader: lambda_2(L_1) = 0, (16) is undefined" if single
                                else None),
        checks=des.checks,
        paper_printed_chi_abscissa=(spectral_abscissa(error_matrix(pr, des, ref.chi))
                                    if ref.chi is not None else None),
        threshold_rounding_band=thr.rounding_band_relative,
        threshold_located_by=thr.threshold_located_by,
        threshold_bisected=thr.bisected_threshold,
        threshold_slow_subsystem=thr.slow_subsystem,
        threshold_status=thr.status.value, **_bracket_fields(thr, proof))
    if sa_err >= 0:
        status, why = _not_hurwitz(W, chi, w_err)
        return ObserverResult(obs, DistributedRecord(status, why, spectral_abscissa_error=sa_err),
                              des, thr, pending_proof=pending, pending_survey=survey)
    progress(f"simulating the distributed loop ({pr.N * (pr.m + 1)} states, chi = {chi:.4g})")
    run = distributed_run(_distributed_context(sc, core, des), chi,
                          t_final=sc.observer.t_final, abscissa=sa_err)
    return ObserverResult(obs, _distributed_record(sc, des, chi, W, sa_err, run), des, thr, run,
                          pending_proof=pending, pending_survey=survey)


def _located_threshold(pr, des):
    """The exact threshold located from the ceiling down (its decades below are
    :func:`_survey_below`'s), or by the upward scan where the downward one does not decide."""
    thr = stability_threshold(pr, des, scan="down")
    return thr if thr.status is ThresholdStatus.OK else stability_threshold(pr, des)


def _survey_below(pr, des, thr, progress, executor):
    """(the threshold with the readings below its crossing, None) run here, or (the
    threshold, their future) with ``executor``; nothing to add after an upward scan."""
    if thr.scanned_from is None:
        return thr, None
    where = "" if executor is None else " on a Dask worker"
    progress(f"reading W(chi) at the decades below the crossing{where}")
    if executor is None:
        return with_survey(thr, threshold_survey(pr, des, thr)), None
    return thr, executor.submit(threshold_survey, pr, des, thr)


def _bracket_proof(pr, des, thr, progress, executor):
    """(the bracket proof's record, None) run here, or (None, the futures of its two ends)
    with ``executor``; (None, None) where there is no threshold to bracket."""
    if thr.status is not ThresholdStatus.OK:
        return None, None
    where = "" if executor is None else " on a Dask worker"
    progress(f"proving a bracket around the threshold (lmi.proofs.verify){where}")
    if executor is None:
        return proven_threshold_bracket(pr, des, thr.threshold), None
    return None, tuple(executor.submit(proven_bracket_end, pr, des, thr.threshold, side)
                       for side in (+1, -1))


def _bracket_fields(thr, proof):
    """threshold_bracket (the proven one, or the undecided scan's), whether it is proven, and
    the proof's record."""
    if proof is not None and proof["proven"]:
        ray = proof.get("stable_above_hi") or {}
        return {"threshold_bracket": proof["bracket"],
                "threshold_bracket_proven": ray.get("holds") is True,
                "threshold_bracket_proof": proof}
    return {"threshold_bracket": thr.bracket, "threshold_bracket_proven": False,
            "threshold_bracket_proof": proof}


def _not_hurwitz(W, chi, w):
    """(status, reason) of a W(chi), eigenvalues ``w``, whose computed abscissa is >= 0:
    "undecided" where that is within the rightmost eigenvalue's rounding level, not "not
    Hurwitz"."""
    sa_err = float(np.max(w.real))
    level = eigenvalue_level(W, w[int(np.argmax(w.real))])
    if sa_err <= level:
        return "undecided", (
            f"at chi = {chi:.6g} the spectral abscissa of W(chi), {sa_err:.3e}, is within its "
            f"rounding level {level:.3e}: double precision does not decide whether W(chi) is "
            "Hurwitz, so the distributed loop is not simulated")
    return "not_applicable", (f"W(chi) is not Hurwitz at chi = {chi:.6g} (spectral abscissa "
                              f"{sa_err:.3e})")


def _distributed_record(sc, des, chi, W, sa_err, run):
    """The distributed loop's record: Theorem 3's limit against its simulation."""
    pr, ref, ob = sc.problem, sc.reference, sc.observer
    p_box = amplitude_range(run.limit, ob.low, ob.high)
    e0 = run.errors[0].max()
    return DistributedRecord(
        status="ok", p_predicted=run.limit["coefficient"], p_simulated=run.p_simulated,
        estimation_error_initial=float(e0), estimation_error_final=float(run.errors[-1].max() / e0),
        spectral_abscissa_error=sa_err, in_U2=run.limit["in_U2"], t_final=run.t_final,
        p_range_over_observer_box=p_box, observer_box=[ob.low, ob.high], observer_seed=ob.seed,
        simulation_status=run.status,
        local_rules_similarity_residual=local_rules_similarity_residual(pr, des, chi),
        condition_W=float(np.linalg.cond(W)), relative_gap=run.relative_gap,
        prediction_relative_accuracy=run.limit["relative_accuracy"],
        paper_printed_p=ref.p_distributed,
        paper_printed_p_reachable_in_box=(bool(p_box[0] <= ref.p_distributed <= p_box[1])
                                          if ref.p_distributed is not None else None))


def _distributed_context(sc, core, design):
    cl = core.closed_loop
    return DistributedContext(sc.problem, design, cl.psi1_hat, cl.slowest_rate, sc.xbar0,
                              sc.observer.xhat0, sc.p0)


def chi_section(sc, core, observer, progress=no_progress, executor=None):
    """The chi ladder for the paper's observer (needs the observer section's design);
    ``executor`` as in :func:`lmi.ladder.chi_ladder`."""
    pr = sc.problem
    if observer is None or observer.design is None:
        return ChiLadder.not_applicable("no distributed observer (see observer.reason)",
                                        pr.lambda2)
    refused = memory_refusal("chi", ladder_memory_bytes(pr, sc.lmi))
    if refused:
        return ChiLadder.not_applicable(refused, pr.lambda2, status="refused")
    ctx = _distributed_context(sc, core, observer.design)

    def rerun(chi, T_list):
        return certified_rerun(ctx, chi, T_list)

    return chi_ladder(pr, observer.design, observer.threshold, sc.lmi, rerun, progress, executor)


def finite_horizon_tasks(sc, core, progress=no_progress, refine=True):
    """The finite-horizon section as one task per horizon, or its settled record.

    Returns
    -------
    HorizonStudy or list of callable
        The record where the section does not run (no accurate P-, or refused by the memory
        budget); else one argument-free task per T_f (:func:`ocp.optimality.horizon_part`),
        which :func:`finite_horizon_of` joins.
    """
    ric = core.solution
    if ric is None or not ric.success:
        return HorizonStudy.not_applicable("no accurate P- to compare against")
    spec = sc.horizons
    refused = memory_refusal("finite_horizon",
                             horizon_memory_bytes(sc.problem, spec.refine_max_intervals))
    if refused:
        fit = horizon_intervals_within(sc.problem, unrefined_max_intervals(spec))
        if fit is not None:
            refused = (f"{refused}, or set [horizons] refine_max_intervals to at most {fit} "
                       f"(now {spec.refine_max_intervals}), the finest graded mesh that fits")
        return HorizonStudy((), Optimality(status="refused", reason=refused))
    return [functools.partial(horizon_part, sc.problem, ric.P, ric.gain, sc.xbar0, Tf,
                              sc.horizons, progress, refine, i == 0)
            for i, Tf in enumerate(sc.horizons.Tf)]


def finite_horizon_of(sc, core, parts):
    """The finite-horizon record from its horizons' parts, each an argument-free callable
    (the task itself, or a future's ``result``), called in order."""
    cl = core.closed_loop
    ric = core.solution
    try:
        return finite_horizon_study(sc.problem, ric.P, ric.gain,
                                    cl.slowest_rate if cl is not None else None, sc.xbar0,
                                    sc.horizons, core.centralized.cost_simulated,
                                    parts=[part() for part in parts])
    except (NumericalFailure, np.linalg.LinAlgError) as exc:
        return HorizonStudy((), Optimality(status="failed", reason=f"numerical failure: {exc}"))


def finite_horizon_section(sc, core, progress=no_progress, refine=True):
    """Finite-horizon transcriptions against the Riccati ODE and J_inf."""
    tasks = finite_horizon_tasks(sc, core, progress, refine)
    if isinstance(tasks, HorizonStudy):
        return tasks
    return finite_horizon_of(sc, core, tasks)
