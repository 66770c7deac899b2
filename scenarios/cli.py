"""The ``patternbench`` command line: list, check, run (thin layer over the runner)."""

import argparse
import json
import os
import shutil
import sys
import tempfile
from pathlib import Path

import numpy as np

from ocp import InputError, NumericalFailure
from ocp.errors import LocatedError
from ocp.optimality import RowOutcome

from .loader import ScenarioError, bundled_scenarios, load_scenario
from .records import run_from_dict, run_to_dict
from .report.claims import limit_verdict
from .results import (fmt_to_accuracy, fmt_value, write_bytes_atomic, write_json_atomic,
                      write_text_atomic)

__all__ = ["main"]




def format_assumptions(assumptions):
    from ocp.assumptions import ASSUMPTION_KEYS
    lines = []
    for k in ASSUMPTION_KEYS:
        d = assumptions[k]
        lines.append(f"  [{'holds' if d['holds'] else 'FAILS'}] {k}: {d['detail']}")
    return "\n".join(lines)


def _status(status):
    """A record's status as it is, for a reader ("not_applicable" -> "not applicable")."""
    return str(status).replace("_", " ")


def _format_riccati(r):
    if r.status == "not_applicable":
        return [f"riccati: {_status(r.status)}: {r.reason}"]
    L = [f"riccati (smallest PSD solution P-): {r.status} via {r.method}; "
         f"unobservable dim {r.unobservable_dim}, residual {r.residual:.2e} "
         f"(relative {r.relative_residual:.2e}), unique PSD: {fmt_value(r.unique_psd)}"]
    s = r.scipy_care or {}
    if s.get("status") == "solved":
        L.append(f"  scipy solve_continuous_are directly: differs by {s['difference']:.2e} "
                 f"(relative), leaves eigenvalue {s['closest_to_zero_scipy'][0]:.3e} where P- "
                 f"leaves {s['closest_to_zero_minimal'][0]:.3e}")
    elif s:
        L.append(f"  scipy solve_continuous_are directly: {s['status']}")
    return L


def _format_centralized(c, reference):
    if c.status == "not_applicable":
        return [f"centralized: {_status(c.status)}: {c.reason}"]
    paper = (f" (paper: ~{fmt_value(reference.p_centralized)})"
             if reference.p_centralized is not None else "")
    # a simulated value is printed to the digits its two simulations share
    x = c.cross_check or {}
    L = [f"centralized: J_inf = 1/2 xbar0' P- xbar0 = {c.cost_analytic:.10g}, simulated cost = "
         f"{fmt_to_accuracy(c.cost_simulated, x.get('cost_relative_difference'))}",
         f"  pattern amplitude p: predicted (Theorem 1) {c.p_predicted:.10g}, simulated "
         f"{fmt_to_accuracy(c.p_simulated, x.get('p_relative_difference'))}{paper}",
         f"  zero eigenvalue |.|/||A~|| = {c.zero_eigenvalue_relative:.1e}, "
         f"slowest rate {c.slowest_rate:.6g}, xbar0 in U1(p0={c.p0}): {fmt_value(c.in_U1)}"]
    if c.zero_modes is not None and c.zero_modes > 1:
        L.append(f"  {c.zero_modes} zero modes (Lemma 3 expects one): the limit is their "
                 f"combination, {fmt_value(c.limit_pattern_residual, '.2e')} away from the pattern "
                 "ray (relative)" + ("" if c.zero_eigenvalue_semisimple else
                                    "; the zero eigenvalue is defective: no limit"))
    if x.get("status") and x["status"] != "ok":
        L.append(f"  cross-check ({x['method']}): {x['status']}")
    return L


def _threshold(o):
    if o.threshold_status == "undecided" and o.threshold_bracket:
        lo, hi = o.threshold_bracket
        return f"undecided in [{lo:.6g}, {hi:.6g}] (rounding)"
    return fmt_value(o.exact_threshold)


def _format_observer(ob):
    o, d = ob.observer, ob.distributed
    if o.status != "ok":
        return [f"distributed observer: {_status(o.status)}: {o.reason}"]
    b16 = (f"evaluates to {o.chi_paper_bound:.6g}" if o.chi_paper_bound is not None
           else f"not defined ({o.chi_paper_bound_reason})")
    band = o.threshold_rounding_band
    # a linear band of more than the threshold itself says only that no chi near it decides
    pct = ("more than 100" if band and band > 1 else f"{100 * band:.2g}") if band else ""
    slow = o.threshold_located_by == "regula falsi on the slow subsystem"
    L = [f"distributed observer: chi used {o.chi_used:.6g} ({o.chi_choice}); bound (16) "
         f"{b16}; exact threshold of W(chi) {_threshold(o)}"
         + (" (located on the slow subsystem" if slow else "")
         + ((f"; W(chi)'s own abscissa leaves +-{pct} % undecided)" if slow else
             f" (+-{pct} %: the abscissa's sign is below its rounding level there)")
            if band and band > 1e-6 else (")" if slow else ""))]
    pf = o.threshold_bracket_proof or {}
    ray = pf.get("stable_above_hi") or {}
    if o.threshold_bracket_proven:
        lo, hi = o.threshold_bracket
        L.append(f"  proven bracket [{lo:.8g}, {hi:.8g}] (relative width "
                 f"{pf['relative_width']:.1e}): W(lo) unstable, W(chi) Hurwitz for every "
                 f"chi >= hi, by lmi.proofs.verify ({ray['by']})")
    elif pf.get("proven"):
        lo, hi = pf["bracket"]
        L.append(f"  W({lo:.8g}) proven unstable and W({hi:.8g}) Hurwitz, but not every chi "
                 f"above: {ray.get('reason') or 'not tried'}")
    elif pf.get("reason"):
        L.append(f"  no proven bracket around the threshold: {pf['reason']}")
    if d.status == "ok":
        acc = d.prediction_relative_accuracy
        rounding = (f", within the prediction's rounding {acc:.1e}"
                    if limit_verdict(d.relative_gap, acc) == "not checkable" else "")
        L.append(f"  Theorem 3: p predicted {fmt_to_accuracy(d.p_predicted, acc)}, simulated "
                 f"{fmt_to_accuracy(d.p_simulated, acc)} (relative gap {d.relative_gap:.1e}"
                 f"{rounding}); estimation error at the end {d.estimation_error_final:.1e} of "
                 "its start")
    else:
        L.append(f"  distributed loop: {d.reason}")
    return L


def _format_ladder(c):
    L = ["chi ladder (chi | effective gain chi*lambda_max(T^-1) | certified | ratio to threshold):"]
    w = max((len(r.key) for r in c.rungs), default=0)
    wp = max((len(cert["point"]) for cert in c.certificate.values()), default=0)
    for r in c.rungs:
        cert = r.certified
        L.append(f"  {r.key:{w}s} {fmt_value(r.chi, '.6g'):>14s} {fmt_value(r.effective_gain, '.4g'):>12s} "
                 f"{'n/a (closed form)' if cert is None else ('yes' if cert else 'NO'):>18s} "
                 f"{fmt_value(r.ratio_to_exact_threshold, '.4g'):>10s}"
                 + ("" if cert is not False else f"  [{r.reason}]"))
    if c.wall_clock_stopped:
        L.append("  stopped by a wall-clock limit of [lmi] (*_seconds), so they can differ on "
                 f"another machine: {', '.join(c.wall_clock_stopped)}")
    if c.certificate:
        L.append("  proofs that W(chi) is Hurwitz for the floats at hand (lmi.proofs.verify), by rung:")
    for k, cert in c.certificate.items():
        verdict = {True: "proven", False: "DISPROVEN", None: "undecided"}[cert["holds"]]
        L.append(f"    {k:{w}s} {cert['point']:{wp}s} {verdict} ({cert['precision']}; margin "
                 f"{cert['margin']:.2e} over level {cert['level']:.2e}; {cert['lyapunov_matrix']})")
    for k, th in c.codesign_thresholds.items():
        via = th.get("found_by")
        L.append(f"  {k}: that design's own exact threshold {th['threshold']:.6g}, so the "
                 f"certified chi is {c.rung(k).chi / th['threshold']:.3g}x it"
                 + (f" ({via})" if via and via != "spectral bisection" else ""))
        if th.get("chain_chi"):
            L.append(f"    its chain certifies that design for every chi >= {th['chain_chi']:.6g} "
                     f"({th['chain_chi'] / th['threshold']:.4g}x)")
    for k, b in c.codesign_bound.items():
        L.append(f"  {k}: " + (f"proven dual bound chi >= {b['value']:.6g}, a relative gap of "
                               f"{fmt_value(b['gap'], '.1e')} to its certified chi"
                               if b["status"] == "proven" else
                               f"no proven dual bound ({b['status']})"))
    for k, rr in c.rerun.items():
        if rr["converges"] is None:
            L.append(f"  distributed loop with the certified {k} chi {rr['reason']}")
            continue
        L.append(f"  distributed loop re-run with the certified {k} chi: "
                 + (f"converges (errors to {rr['estimation_error_final']:.1e}, limit gap "
                    f"{fmt_value(rr['relative_gap'], '.1e')})" if rr["converges"]
                    else f"DOES NOT converge ({rr.get('reason') or rr.get('relative_gap')})"))
    return L


def _format_horizons(fh):
    opt = fh.optimality
    if opt.status != "ok":
        return [f"finite horizon: {_status(opt.status)}: {opt.reason}"]
    not_run = sum(1 for r in fh.rows if r.outcome == RowOutcome.NOT_RUN)
    L = [f"finite horizon: {len(fh.rows)} transcription rows, "
         f"{sum(1 for r in fh.rows if r.outcome == RowOutcome.SOLVED)} solved"
         + (f", {not_run} not run (see their status)" if not_run else "")
         + f"; J_inf = {opt.cost_infinite:.10g}, "
         f"|J_inf - J_T|/J_inf at the largest T_f = {opt.max_gap_largest_Tf:.1e}; "
         f"J_T increasing: {fmt_value(opt.J_T_increasing)}"]
    for r in opt.shooting_intervals_needed:
        L.append(f"  T_f = {r['Tf']:g}: shooting with {r['intervals']} intervals ({r['mesh']} mesh) "
                 f"is within {fmt_value(r['relative_gap'], '.1e')} of the Riccati ODE"
                 + ("" if r["meets_target"] else f" [misses 1e-6{'; ' + r['note'] if r.get('note') else ''}]"))
    return L


def format_summary(run, reference=None):
    """Readable text summary of a :class:`~scenarios.records.RunResult`."""
    from .loader import ReferenceValues
    reference = reference or ReferenceValues()
    g = run.core.graph
    L = [f"scenario {run.scenario}: n = {g.n} agents, m = {g.m} "
         f"leaders, a = {fmt_value(g.a)}, r = {fmt_value(g.r)}",
         "assumptions:", format_assumptions(run.core.assumptions),
         f"  lambda_2(L_1) of the leader graph = {g.lambda2_leader_graph:.6f}"]
    L += _format_riccati(run.core.riccati)
    L += _format_centralized(run.core.centralized, reference)
    if run.observer is not None:
        L += _format_observer(run.observer)
    c = run.chi
    if c is not None and not c.computed and run.observer is not None \
            and run.observer.observer.status == "ok":
        L.append(f"chi ladder: {_status(c.status)}: {c.reason}")
    if c is not None and c.computed:
        L += _format_ladder(c)
    if run.finite_horizon is not None and (run.finite_horizon.rows
                                           or run.finite_horizon.optimality.status == "refused"):
        L += _format_horizons(run.finite_horizon)
    if run.seconds:
        L.append("seconds by section: " + ", ".join(f"{k} {v:.1f}" for k, v in run.seconds.items()))
    L.append(f"total {run.seconds_total:.1f} s")
    return "\n".join(L)


def _progress(quiet):
    if quiet:
        return lambda msg: None
    return lambda msg: print(f"  .. {msg}", file=sys.stderr, flush=True)


def cmd_list(_args):
    for name, path in bundled_scenarios().items():
        try:
            desc = load_scenario(path).description
        except ScenarioError as exc:
            desc = f"(invalid: {exc})"
        print(f"{name:28s} {desc}")
    return 0


def cmd_check(args):
    from ocp.assumptions import check_assumptions
    sc = load_scenario(args.scenario)
    diag = check_assumptions(sc.problem)
    print(f"scenario {sc.name} ({sc.path})")
    for d in diag.values():
        print(f"  [{'holds' if d.holds else 'FAILS'}] {d.label}: {d.detail}")
    return 0 if all(d.holds for d in diag.values()) else 1


#: Smallest m(n+m) for which `run` starts a local Dask worker for the finite-horizon section:
#: below it the cluster's start costs more than the overlap saves (benchmarks/run_times.py).
#: The run with a worker also keeps this process's BLAS on one thread meanwhile, as the chi
#: section's mid-sized matrices want (a second BLAS thread contends for the core instead).
PARALLEL_MIN_SIZE = 100
#: Leader selection: the most connected candidate sets of one k evaluated one by one, and the
#: most evaluations of one k's branch and bound.
EXHAUSTIVE_LIMIT = 2000
NODE_LIMIT = 20000


def _security(args):
    """The TLS credentials of ``--tls-*`` (None: Dask's own configuration), checked before
    anything runs; they need ``--scheduler``."""
    from .cluster import tls_security
    sec = tls_security(args.tls_ca_file, args.tls_cert, args.tls_key)
    if sec is not None and not args.scheduler:
        raise ScenarioError("--tls-ca-file", "--scheduler", "TLS options are for a running "
                            "scheduler: give its tls://HOST:PORT address")
    return sec


def _add_cluster_options(p, what):
    p.add_argument("--scheduler", help=f"address of a running Dask scheduler (tls://HOST:PORT, "
                   f"or tcp:// on a private network) {what}")
    p.add_argument("--tls-ca-file", help="CA certificate that signed the scheduler's (as "
                   "`dask scheduler --tls-ca-file`)")
    p.add_argument("--tls-cert", help="this client's certificate, signed by a CA the scheduler "
                   "trusts")
    p.add_argument("--tls-key", help="this client's private key")


def cmd_run(args):
    from .runner import SECTIONS, run_scenario
    sc = load_scenario(args.scenario)
    out = Path(args.out) if args.out else Path("out") / sc.name
    if out.exists() and not out.is_dir():
        raise ScenarioError(out, "--out", "exists and is not a directory")
    sections = tuple(args.sections.split(",")) if args.sections else SECTIONS
    unknown = set(sections) - set(SECTIONS)
    if unknown:
        raise ScenarioError(args.scenario, "--sections",
                            f"unknown section {sorted(unknown)[0]!r}; expected {', '.join(SECTIONS)}")
    client = cluster = None
    security = _security(args)
    both = "finite_horizon" in sections and bool({"observer", "chi"} & set(sections))
    big = sc.problem.m * sc.problem.N >= PARALLEL_MIN_SIZE
    if both and not args.serial and (args.scheduler or ((os.cpu_count() or 1) >= 2 and big)):
        from .cluster import dask_client
        if args.scheduler:   # the user asked for that cluster: a failure is theirs to fix
            client, cluster = dask_client(args.scheduler, 1, security)
        else:
            try:
                # the worker joins while the core section runs here
                client, cluster = dask_client(None, 1, wait=False)
            except (OSError, RuntimeError, TimeoutError) as exc:
                _progress(args.quiet)(f"no local Dask worker ({exc}); running every section "
                                      "here")
    try:
        run = run_scenario(sc, sections=sections, progress=_progress(args.quiet), client=client)
    finally:
        if client is not None:
            from .cluster import close_client
            close_client(client, cluster)
    # build everything in a staging folder, then move it into place
    out.parent.mkdir(parents=True, exist_ok=True)
    stage = Path(tempfile.mkdtemp(prefix=f".{out.name}.", dir=out.parent))
    try:
        write_json_atomic(stage / "results.json", run_to_dict(run))
        if not args.no_report:
            from .report import trajectories
            traj = trajectories(run)
            with open(stage / "trajectories.npz", "wb") as fh:
                np.savez_compressed(fh, **traj)
            _write_report(stage, sc, run, traj)
        out.mkdir(exist_ok=True)
        for f in stage.iterdir():
            f.replace(out / f.name)
    finally:
        shutil.rmtree(stage, ignore_errors=True)
    print(format_summary(run, sc.reference))
    print(f"results written to {out / 'results.json'}")
    return 0


def _write_report(folder, sc, run, traj):
    """Write the figures and reports into ``folder``; returns (filenames, why) of each figure
    the records do not support."""
    from .report import make_figures, render_html, render_markdown
    skipped = []
    figs = make_figures(sc, run, traj, skipped)
    for name, _, png in figs:
        write_bytes_atomic(folder / name, png)
    write_text_atomic(folder / "report.md", render_markdown(sc, run, figs))
    write_text_atomic(folder / "report.html", render_html(sc, run, figs))
    return skipped


def cmd_figures(args):
    """Regenerate figures and reports from DIR/results.json (+ trajectories.npz), no recomputation."""
    sc = load_scenario(args.scenario)
    out = Path(args.out) if args.out else Path("out") / sc.name
    rpath = out / "results.json"
    try:
        res = json.loads(rpath.read_text())
    except FileNotFoundError:
        raise ScenarioError(rpath, "results.json", "not found: run `patternbench run` first") from None
    except json.JSONDecodeError as exc:
        raise ScenarioError(rpath, "results.json", f"not valid JSON: {exc}") from None
    if not isinstance(res, dict) or res.get("scenario") != sc.name:
        got = res.get("scenario") if isinstance(res, dict) else None
        raise ScenarioError(rpath, "scenario", f"is {got!r}, expected {sc.name!r}")
    try:
        run = run_from_dict(res)
    except (KeyError, TypeError) as exc:
        raise ScenarioError(rpath, "results.json", f"not a patternbench results file ({exc})") from None
    traj = {}
    if (out / "trajectories.npz").exists():
        with np.load(out / "trajectories.npz") as z:
            traj = {k: z[k] for k in z.files}
    skipped = _write_report(out, sc, run, traj)
    print(f"figures and reports regenerated in {out}")
    for names, why in skipped:
        print(f"  not drawn: {', '.join(names)}: {why}")
    return 0


def cmd_compare(args):
    """Just the analytic-vs-numerical comparison (core + finite horizon, no shooting refinement)."""
    from .report import format_comparison
    from .runner import run_scenario
    sc = load_scenario(args.scenario)
    run = run_scenario(sc, sections=("core", "finite_horizon"), progress=_progress(args.quiet),
                       refine=False)
    print(format_comparison(run.finite_horizon))
    return 0


def cmd_study(args):
    """A parameter sweep on Dask (a local cluster, or the one at --scheduler)."""
    from .studies import load_study, run_study
    study = load_study(args.study)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(out, "--out", "exists and is not a directory")
    if args.workers is not None and args.workers < 1:
        raise ScenarioError(args.study, "--workers", f"expected a positive integer, got {args.workers}")
    rows, skipped, interrupted = run_study(study, out, args.scheduler, args.workers, args.quiet,
                                           _security(args))
    from .report import render_study_html
    growth = json.loads((out / "study.json").read_text()).get("growth")
    write_text_atomic(out / "report.html", render_study_html(study, rows, growth))
    failed = sum(1 for r in rows if r["status"] == "failed")
    na = sum(1 for r in rows if r["status"] == "not_applicable")
    print(f"study {study.name}: {len(rows)} of {len(study.points)} points finished "
          f"({skipped} skipped as already done), {failed} failed, {na} not applicable; "
          f"{out / 'study.csv'}")
    if interrupted:
        print("interrupted: the finished points are kept; the same command resumes", file=sys.stderr)
        return 130
    # a study whose every point failed has answered nothing
    return 1 if rows and failed == len(rows) else 0


def cmd_leaders(args):
    """Leader selection on Dask: the best k extra leaders for k = 0..K, each verified."""
    from ocp.leader_selection import OBJECTIVES
    from .leaders import select_leaders
    sc = load_scenario(args.scenario)
    if args.extra < 0:
        raise ScenarioError(args.scenario, "--extra", f"expected a non-negative integer, got {args.extra}")
    if args.objective not in OBJECTIVES:
        raise ScenarioError(args.scenario, "--objective", f"expected one of {', '.join(OBJECTIVES)}")
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise ScenarioError(out, "--out", "exists and is not a directory")
    for key in ("exhaustive_limit", "node_limit"):
        if getattr(args, key) < 1:
            raise ScenarioError(args.scenario, "--" + key.replace("_", "-"),
                                f"expected a positive integer, got {getattr(args, key)}")
    res = select_leaders(sc, args.extra, args.objective, out, args.scheduler, args.workers,
                         args.exhaustive_limit, args.quiet, _security(args),
                         node_limit=args.node_limit)
    from .report import render_leaders_html
    write_text_atomic(out / "report.html", render_leaders_html(sc, res))
    print(f"leaders for {sc.name}, objective {res['objective']}; required {res['required']}")
    for e in res["best"]:
        if e.get("leaders") is None:
            print(f"  k = {e['extra']}: none ({e['reason']})")
        else:
            proof = "proven optimal" if e["proven_optimal"] else "not proven optimal"
            if "lower_bound" in e and not e["proven_optimal"]:
                proof += f", lower bound {e['lower_bound']:.8g}"
            failed = f", {e['failed']} failed" if e["failed"] else ""
            print(f"  k = {e['extra']}: {e['leaders']} -> {e['value']:.8g} ({e['method']}, "
                  f"{proof}; {e['evaluated']} sets evaluated{failed}; verified by a full run: "
                  f"{fmt_value(e['verified'])})")
    own = res["scenario_leaders"]
    print(f"  the scenario's own leaders {own['leaders']}: {fmt_value(own['value'], '.8g')}")
    print(f"written to {out / 'leaders.json'}")
    return 0


def build_parser():
    p = argparse.ArgumentParser(prog="patternbench", description=(
        "Pattern formation by intrinsic optimal control: analytic vs numerical optima, "
        "distributed observers and LMI bounds on the coupling gain."))
    sub = p.add_subparsers(dest="command", required=True)
    sub.add_parser("list", help="list the bundled scenarios").set_defaults(func=cmd_list)
    c = sub.add_parser("check", help="assumption table (exit 0 all hold, 1 some fail)")
    c.add_argument("scenario", help="path to a TOML file or a bundled scenario name")
    c.set_defaults(func=cmd_check)
    r = sub.add_parser("run", help="run every section and write DIR/results.json")
    r.add_argument("scenario", help="path to a TOML file or a bundled scenario name")
    r.add_argument("--out", help="output folder (default out/NAME)")
    r.add_argument("--quiet", action="store_true", help="no progress messages")
    r.add_argument("--sections", help="comma-separated subset of core,observer,finite_horizon,chi")
    r.add_argument("--no-report", action="store_true", help="write results.json only")
    r.add_argument("--serial", action="store_true",
                   help="run every section in this process, with BLAS on every core (default: "
                        "one BLAS thread per process; with two or more cores and "
                        "m(n+m) >= 100: the finite-horizon section, then the chi ladder's "
                        "per-leader co-design and consensus rung and the observer's bracket "
                        "proof, run on a local Dask worker meanwhile; a rung, or else an end "
                        "of the proof, taken back here where this process would wait and the "
                        "worker has not begun it)")
    _add_cluster_options(r, "for the finite-horizon section")
    r.set_defaults(func=cmd_run)
    f = sub.add_parser("figures", help="regenerate figures/reports from an existing results.json")
    f.add_argument("scenario", help="path to a TOML file or a bundled scenario name")
    f.add_argument("--out", help="the folder a run wrote (default out/NAME)")
    f.set_defaults(func=cmd_figures)
    cp_ = sub.add_parser("compare", help="print the analytic-vs-numerical comparison only")
    cp_.add_argument("scenario", help="path to a TOML file or a bundled scenario name")
    cp_.add_argument("--quiet", action="store_true", help="no progress messages")
    cp_.set_defaults(func=cmd_compare)
    s = sub.add_parser("study", help="a parameter sweep of a base scenario, on Dask")
    s.add_argument("study", help="path to a study TOML file")
    s.add_argument("--out", required=True, help="output folder (resumed if it holds this study)")
    _add_cluster_options(s, "(default: a local cluster)")
    s.add_argument("--workers", type=int, help="local workers (default: the cores)")
    s.add_argument("--quiet", action="store_true", help="no progress bar")
    s.set_defaults(func=cmd_study)
    ld = sub.add_parser("leaders", help="choose leaders: the best k extra for k = 0..K, on Dask")
    ld.add_argument("scenario", help="path to a TOML file or a bundled scenario name")
    ld.add_argument("--extra", type=int, required=True, help="largest number K of extra leaders")
    ld.add_argument("--objective", default="trace", help="trace | gain | norm_P")
    ld.add_argument("--out", required=True, help="output folder")
    _add_cluster_options(ld, "(default: a local cluster)")
    ld.add_argument("--workers", type=int, help="local workers (default: the cores)")
    ld.add_argument("--exhaustive-limit", type=int, default=EXHAUSTIVE_LIMIT,
                    help="largest number of connected candidate sets evaluated one by one per "
                         "k; above it, branch and bound (trace) or greedy + 1-swap")
    ld.add_argument("--node-limit", type=int, default=NODE_LIMIT,
                    help="largest number of evaluations of one k's branch and bound")
    ld.add_argument("--quiet", action="store_true", help="no progress messages")
    ld.set_defaults(func=cmd_leaders)
    return p


def blas_threads(args):
    """The BLAS threads of this process: every core with ``run --serial``, else one. The
    parallelism of a run is across processes (a local Dask worker has one thread too), so
    that the processes of a run never use more threads than there are cores, and a busy
    machine's cores are not oversubscribed (OpenBLAS threads spin while they wait)."""
    return (os.cpu_count() or 1) if getattr(args, "serial", False) else 1


def main(argv=None):
    from threadpoolctl import threadpool_limits
    args = build_parser().parse_args(argv)
    try:
        with threadpool_limits(limits=blas_threads(args)):
            return args.func(args)
    except KeyboardInterrupt:     # the results are written atomically: nothing is half-done
        print("patternbench: interrupted", file=sys.stderr)
        return 130
    except LocatedError as exc:      # a file or option, and what was expected of it
        print(f"patternbench: {exc}", file=sys.stderr)
        return 2
    except InputError as exc:
        print(f"patternbench: {getattr(args, 'scenario', '')}: {exc}", file=sys.stderr)
        return 2
    except NumericalFailure as exc:   # sections record these; one that escapes is still one line
        print(f"patternbench: {getattr(args, 'scenario', '')}: numerical failure: {exc}",
              file=sys.stderr)
        return 1


if __name__ == "__main__":
    sys.exit(main())
