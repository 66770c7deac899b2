"""Benchmark: the chi LMIs by each solver on the same problems, as ratios in one run.

The one-variable LMIs (Schur condition (15), fixed-T condition (14)) by the project's
interior point in one variable, CVXOPT, Clarabel and SCS; the co-designs by the project's
primal-dual and barrier methods and Clarabel. Clarabel and SCS run up to
``--svec-max-size``. Every result goes through the same independent certificate
(:func:`lmi.certificate.certify`). BLAS is pinned to one thread; each time is the median of
``--repeat`` runs.

    python -m benchmarks.lmi_solvers [--scenarios path_5,paper_3x3] [--repeat 3]
        [--skip lmi_schur_clarabel] [--svec-max-size 200] [--json out.json]

Prints one row per (problem, rung, solver): seconds, ratio to the project's default
solver for that rung, chi and whether it is certified.
"""

import argparse
import statistics
import time

from threadpoolctl import threadpool_limits

from lmi.chi import lmi_fixed_T, lmi_schur
from lmi.codesign import codesign
from lmi.ladder import LadderSettings
from ocp import minimal_psd_riccati
from ocp.observer import design_observer
from scenarios import load_scenario

from .common import write_rows

#: Co-design time budget: the run's default (`[lmi] codesign_seconds`); the paper_3x3
#: co-designs converge well inside it.
CODESIGN_SECONDS = LadderSettings().codesign_seconds

#: (rung, solver label, call); the first solver of each rung is the project's default
CASES = [
    ("lmi_schur", "barrier", lambda p, d: lmi_schur(p, d, "barrier")),
    ("lmi_schur", "cvxopt", lambda p, d: lmi_schur(p, d, "cvxopt")),
    ("lmi_schur", "clarabel", lambda p, d: lmi_schur(p, d, "clarabel")),
    ("lmi_schur", "scs", lambda p, d: lmi_schur(p, d, "scs")),
    ("lmi_fixed_T", "barrier", lambda p, d: lmi_fixed_T(p, d, "barrier")),
    ("lmi_fixed_T", "cvxopt", lambda p, d: lmi_fixed_T(p, d, "cvxopt")),
    ("lmi_fixed_T", "clarabel", lambda p, d: lmi_fixed_T(p, d, "clarabel")),
    ("lmi_fixed_T", "scs", lambda p, d: lmi_fixed_T(p, d, "scs")),
    ("codesign_common", "barrier",
     lambda p, d: codesign(p, d, False, "barrier", max_seconds=CODESIGN_SECONDS)),
    ("codesign_common", "primal_dual",
     lambda p, d: codesign(p, d, False, "primal_dual", max_seconds=CODESIGN_SECONDS)),
    ("codesign_common", "clarabel", lambda p, d: codesign(p, d, False, "clarabel")),
    ("codesign_per_leader", "primal_dual",
     lambda p, d: codesign(p, d, True, "primal_dual", max_seconds=CODESIGN_SECONDS)),
    ("codesign_per_leader", "barrier",
     lambda p, d: codesign(p, d, True, "barrier", max_seconds=CODESIGN_SECONDS)),
    ("codesign_per_leader", "clarabel", lambda p, d: codesign(p, d, True, "clarabel")),
]

#: Solvers that factorise the svec'd PSD cone (dimension ~ (block size)^2 / 2): not run
#: above ``--svec-max-size`` (their KKT system grows with the square of the block size).
SVEC_SOLVERS = ("clarabel", "scs")


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="path_5,paper_3x3")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--skip", default="", help="comma-separated rung_solver pairs to leave out")
    ap.add_argument("--svec-max-size", type=int, default=200,
                    help="largest m(n+m) given to Clarabel and SCS")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    skip = set(filter(None, args.skip.split(",")))
    rows = []
    with threadpool_limits(limits=1):
        for name in args.scenarios.split(","):
            pr = load_scenario(name).problem
            ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
            des = design_observer(pr, ric.P)
            base = {}
            for rung, label, fn in CASES:
                if f"{rung}_{label}" in skip:
                    continue
                if label in SVEC_SOLVERS and pr.m * pr.N > args.svec_max_size:
                    continue
                times, r = [], None
                for _ in range(args.repeat):
                    t0 = time.perf_counter()
                    r = fn(pr, des)
                    times.append(time.perf_counter() - t0)
                sec = statistics.median(times)
                base.setdefault(rung, sec)
                checks = r.checks or {}
                row = {"scenario": name, "size": pr.m * pr.N, "rung": rung, "solver": label,
                       "seconds": sec, "ratio_to_default": sec / base[rung], "chi": r.chi,
                       "certified": bool(r.certified), "status": r.solver_status,
                       "newton_systems": checks.get("newton_steps", checks.get("barrier_steps"))}
                rows.append(row)
                print(f"{name:10s} m(n+m)={row['size']:4d} {rung:20s} {label:9s} {sec:9.3f} s "
                      f"x{row['ratio_to_default']:9.2f}  chi {r.chi}  certified {r.certified} "
                      f"({r.solver_status})", flush=True)
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
