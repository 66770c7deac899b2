"""Benchmark: the chi LMIs by each solver on the same problems, as ratios in one run.

The one-variable LMIs (Schur condition (15), fixed-T condition (14)) by the project's
interior point in one variable, CVXOPT, Clarabel and SCS; the co-designs by the project's
primal-dual and barrier methods, Clarabel, and the common-T co-design restricted to T = I
(:func:`lmi.ladder.consensus_lyapunov.identity_codesign`, one scalar search), which the run takes
where its gain is lower. Clarabel and SCS run up to ``--svec-max-size``. Every result goes
through its own independent certificate. BLAS is pinned to one thread; each time is the
median of ``--repeat`` runs; the peak memory (numpy's allocations, as tracemalloc sees them)
is measured in one further, untimed run of each case.

    python -m benchmarks.lmi_solvers [--scenarios path_5,paper_3x3] [--repeat 3]
        [--skip lmi_schur_clarabel] [--svec-max-size 200] [--no-memory] [--json out.json]

Prints one row per (problem, rung, solver): seconds, ratio to the project's default
solver for that rung, peak memory, chi, the effective gain chi lambda_max(T^{-1}), its
ratio to the paper design's at its exact threshold, and whether it is certified; for a
co-design also its proven dual bound (:mod:`lmi.proofs.dual_bound`) and the relative gap.
"""

import argparse
import statistics
import time
import tracemalloc

from threadpoolctl import threadpool_limits

from lmi.ladder.chi import lmi_fixed_T, lmi_schur
from lmi.ladder.codesign import codesign
from lmi.ladder.consensus_lyapunov import identity_codesign
from lmi.ladder import LadderSettings
from lmi.proofs.dual_bound import BoundStatus, relative_gap
from ocp import minimal_psd_riccati
from ocp.observer import (design_observer, effective_gain, paper_chi_bound,
                          stability_threshold)
from scenarios import load_scenario

from .common import write_rows

#: Co-design work budget: the run's default (`[lmi] codesign_gflop`); the paper_3x3
#: co-designs converge well inside it.
CODESIGN_GFLOP = LadderSettings().codesign_gflop

#: (rung, solver label, call(problem, design, the paper design's effective gain at its exact
#: threshold)); the first solver of each rung is the project's default
CASES = [
    ("lmi_schur", "barrier", lambda p, d, _g: lmi_schur(p, d, "barrier")),
    ("lmi_schur", "cvxopt", lambda p, d, _g: lmi_schur(p, d, "cvxopt")),
    ("lmi_schur", "clarabel", lambda p, d, _g: lmi_schur(p, d, "clarabel")),
    ("lmi_schur", "scs", lambda p, d, _g: lmi_schur(p, d, "scs")),
    ("lmi_fixed_T", "barrier", lambda p, d, _g: lmi_fixed_T(p, d, "barrier")),
    ("lmi_fixed_T", "cvxopt", lambda p, d, _g: lmi_fixed_T(p, d, "cvxopt")),
    ("lmi_fixed_T", "clarabel", lambda p, d, _g: lmi_fixed_T(p, d, "clarabel")),
    ("lmi_fixed_T", "scs", lambda p, d, _g: lmi_fixed_T(p, d, "scs")),
    ("codesign_common", "barrier",
     lambda p, d, _g: codesign(p, d, False, "barrier", gflop=CODESIGN_GFLOP)),
    ("codesign_common", "primal_dual",
     lambda p, d, _g: codesign(p, d, False, "primal_dual", gflop=CODESIGN_GFLOP)),
    ("codesign_common", "clarabel", lambda p, d, _g: codesign(p, d, False, "clarabel")),
    # the search starts where the run's does: the paper design's gain at its threshold, or
    # at bound (16) without one
    ("codesign_common", "identity", lambda p, d, g: identity_codesign(
        p, d, g or effective_gain(paper_chi_bound(d), [d.T]))),
    ("codesign_per_leader", "primal_dual",
     lambda p, d, _g: codesign(p, d, True, "primal_dual", gflop=CODESIGN_GFLOP)),
    ("codesign_per_leader", "barrier",
     lambda p, d, _g: codesign(p, d, True, "barrier", gflop=CODESIGN_GFLOP)),
    ("codesign_per_leader", "clarabel", lambda p, d, _g: codesign(p, d, True, "clarabel")),
]

#: Solvers that factorise the svec'd PSD cone (dimension ~ (block size)^2 / 2): not run
#: above ``--svec-max-size`` (their KKT system grows with the square of the block size).
SVEC_SOLVERS = ("clarabel", "scs")


def _peak_bytes(fn):
    """Peak bytes numpy allocated (tracemalloc) during one call of ``fn``."""
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def _case_row(name, pr, des, gain, rung, label, fn, repeat, memory):
    """One case's row: median seconds of ``repeat`` calls, the last call's result and, with
    ``memory``, the peak of a further call."""
    times, r = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        r = fn(pr, des, gain)
        times.append(time.perf_counter() - t0)
    checks = r.checks or {}
    g = getattr(r, "effective_gain", None)
    bound = getattr(r, "dual_bound", None)
    proven = bound is not None and bound.status is BoundStatus.PROVEN
    return {"scenario": name, "size": pr.m * pr.N, "rung": rung, "solver": label,
            "seconds": statistics.median(times), "chi": r.chi, "effective_gain": g,
            "gain_ratio": g / gain if g is not None and gain else None,
            "peak_mib": _peak_bytes(lambda: fn(pr, des, gain)) / 2**20 if memory else None,
            "certified": bool(r.certified), "status": r.solver_status,
            "newton_systems": checks.get("newton_steps", checks.get("barrier_steps")),
            "dual_bound": bound.value if proven else None,
            "gap": relative_gap(r.chi if r.certified else None, bound),
            "point": r.point if r.certified else None}


def _threshold_gain(pr, des):
    """The paper design's effective gain at its exact threshold (None without one)."""
    th = stability_threshold(pr, des).threshold
    return None if th is None else effective_gain(th, [des.T])


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="path_5,paper_3x3")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip", default="", help="comma-separated rung_solver pairs to leave out")
    ap.add_argument("--svec-max-size", type=int, default=200,
                    help="largest m(n+m) given to Clarabel and SCS")
    ap.add_argument("--no-memory", action="store_true", help="do not measure peak memory")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    rows = []
    with threadpool_limits(limits=1):
        for name in args.scenarios.split(","):
            pr = load_scenario(name).problem
            ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
            des = design_observer(pr, ric.P)
            gain, base = _threshold_gain(pr, des), {}
            for rung, label, fn in CASES:
                if (f"{rung}_{label}" in skip
                        or label in SVEC_SOLVERS and pr.m * pr.N > args.svec_max_size):
                    continue
                row = _case_row(name, pr, des, gain, rung, label, fn, args.repeat,
                                not args.no_memory)
                base.setdefault(rung, row["seconds"])
                row["ratio_to_default"] = row["seconds"] / base[rung]
                rows.append(row)
                print(f"{name:10s} m(n+m)={row['size']:4d} {rung:20s} {label:9s} "
                      f"{row['seconds']:9.3f} s x{row['ratio_to_default']:9.2f}  "
                      f"chi {row['chi']}  gain ratio {row['gain_ratio']}  "
                      f"certified {row['certified']} ({row['status']})"
                      + (f"  dual bound {row['dual_bound']:.6g}, gap {row['gap']:.1e}"
                         if row["gap"] is not None else ""), flush=True)
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
