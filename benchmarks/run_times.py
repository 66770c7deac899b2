"""Benchmark: wall time of every section of every bundled scenario, as `run` spends it.

Runs :func:`scenarios.runner.run_scenario` (no report) on each scenario named, BLAS on
one thread, in two modes side by side: ``serial`` (every section in this process) and
``dask`` (a one-worker local Dask cluster shares the work with this process, as `patternbench
run` does on two or more cores, docs/methods.md; the cluster's start is part of the wall). Prints the seconds of each section, the walls and their ratio;
``--json`` writes them, with P^-'s seconds and the centralized loop's modal simulation
next to its cross-check's (a check must cost less than what it checks).

The main job, ``patternbench run`` with its report, is timed as a user meets it: a fresh
process per run (interpreter start, imports, the local cluster, the figures), the median of
``--cli-repeat`` runs of each of ``--cli-scenarios``, BLAS on one thread.

    python -m benchmarks.run_times [--scenarios paper_3x3,path_5] [--modes serial,dask]
                                   [--cli-scenarios paper_3x3] [--cli-repeat 3]
                                   [--json out.json]
"""

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time

from threadpoolctl import threadpool_limits

from ocp.transcription import clear_conic_cache
from scenarios import bundled_scenarios, load_scenario
from scenarios.cluster import close_client, dask_client
from scenarios.runner import run_scenario

from .common import write_rows

MODES = ("serial", "dask")


def _timed_run(name, mode):
    sc = load_scenario(name)
    # every run starts cold, as a fresh `patternbench run` does: a serial run would otherwise
    # reuse the conic solvers that a run before it in this process built for the same sparsity
    # (a Dask worker is a new process each time)
    clear_conic_cache()
    t0 = time.perf_counter()
    if mode == "serial":
        run = run_scenario(sc)
    else:
        client, cluster = dask_client(None, 1)
        try:
            run = run_scenario(sc, client=client)
        finally:
            close_client(client, cluster)
    return run, time.perf_counter() - t0


def _cli_wall(name):
    """Seconds of one ``patternbench run NAME`` (report included) in a fresh process."""
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1",
               MPLBACKEND="Agg")
    with tempfile.TemporaryDirectory() as out:
        t0 = time.perf_counter()
        subprocess.run([sys.executable, "-m", "scenarios.cli", "run", name, "--out", out,
                        "--quiet"], check=True, env=env, stdout=subprocess.DEVNULL)
        return time.perf_counter() - t0


def _cli_rows(names, repeat):
    rows = []
    for name in filter(None, names.split(",")):
        walls = [_cli_wall(name) for _ in range(repeat)]
        rows.append({"scenario": name, "mode": "cli", "total": statistics.median(walls),
                     "walls": walls})
        print(f"{name:28s} cli     median wall {rows[-1]['total']:8.1f} s of {repeat}",
              flush=True)
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(bundled_scenarios()))
    ap.add_argument("--modes", default=",".join(MODES), help="serial, dask or both")
    ap.add_argument("--cli-scenarios", default="paper_3x3",
                    help="scenarios whose `patternbench run` with its report is timed")
    ap.add_argument("--cli-repeat", type=int, default=3)
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    modes = args.modes.split(",")
    if set(modes) - set(MODES):
        ap.error(f"--modes: expected a subset of {', '.join(MODES)}")
    rows = []
    with threadpool_limits(limits=1):
        for name in args.scenarios.split(","):
            walls = {}
            for mode in modes:
                run, wall = _timed_run(name, mode)
                walls[mode] = wall
                c = run.core.centralized
                rows.append({"scenario": name, "mode": mode, "seconds": run.seconds,
                             "total": wall, "riccati": run.core.riccati.seconds,
                             "simulation": c.seconds_simulation,
                             "cross_check": c.seconds_cross_check})
                print(f"{name:28s} {mode:7s} total {wall:8.1f} s   "
                      + "  ".join(f"{k} {v:.1f}" for k, v in run.seconds.items()), flush=True)
            if len(walls) == 2:
                print(f"{name:28s} dask / serial wall: {walls['dask'] / walls['serial']:.2f}")
    rows += _cli_rows(args.cli_scenarios, args.cli_repeat)
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
