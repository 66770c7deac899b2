"""Benchmark: wall time of every section of every bundled scenario, as `run` spends it.

Runs :func:`scenarios.runner.run_scenario` (no report) on each scenario named, BLAS on
one thread, and prints the seconds of each section and in all; ``--json`` writes them.

    python benchmarks/run_times.py [--scenarios paper_3x3,path_5] [--json out.json]
"""

import argparse
import json
import os
import platform
import time
from datetime import date

from threadpoolctl import threadpool_limits

from scenarios import bundled_scenarios, load_scenario
from scenarios.runner import run_scenario


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(bundled_scenarios()))
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    rows = []
    with threadpool_limits(limits=1):
        for name in args.scenarios.split(","):
            t0 = time.perf_counter()
            run = run_scenario(load_scenario(name))
            wall = time.perf_counter() - t0
            rows.append({"scenario": name, "seconds": run.seconds, "total": wall})
            print(f"{name:28s} total {wall:8.1f} s   "
                  + "  ".join(f"{k} {v:.1f}" for k, v in run.seconds.items()), flush=True)
    if args.json:
        meta = {"date": date.today().isoformat(), "machine": platform.machine(),
                "cores": os.cpu_count(),
                "python": platform.python_version(),
                "command": f"python benchmarks/run_times.py --scenarios {args.scenarios}"}
        with open(args.json, "w") as fh:
            json.dump({"meta": meta, "rows": rows}, fh, indent=1)


if __name__ == "__main__":
    main()
