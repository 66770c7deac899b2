"""Benchmark: `patternbench run` idle and beside busy processes, with and without --serial.

Each row is a fresh ``patternbench run SCENARIO`` (report included), as a user meets it, on
an idle machine or beside ``--busy`` CPU-bound processes (each a Python loop that stops by
itself after an hour, and is ended with the benchmark). Two things are measured:

- the wall seconds (the median of ``--repeat`` runs), under the thread policy of the CLI:
  one BLAS thread per process, or every core with ``--serial``;
- the run's claims (:func:`benchmarks.compare_runs.claims`) against the committed run in
  docs/data/runs: the same certified rungs and the same chi, whatever the load.

``--keep DIR`` keeps each loaded run's results.json in DIR/SCENARIO/ (docs/data/load holds the
committed ones, which the tests compare with docs/data/runs). ``--timeout SECONDS`` ends a run
that takes longer (its row says so, with no median): a benchmark measures time, and a row
that would take an hour says what it needs to. ``--json`` is rewritten after every row.

    python -m benchmarks.thread_load [--scenarios paper_3x3,stripes_7x7] [--busy 2]
                                     [--repeat 3] [--timeout 900] [--keep docs/data/load]
                                     [--json out.json]
"""

import argparse
import json
import os
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from .common import write_rows
from .compare_runs import certified_rungs, claims, differences

ROOT = Path(__file__).resolve().parent.parent
#: A CPU-bound process that stops by itself.
_BUSY = "import time\nt = time.monotonic()\nwhile time.monotonic() - t < 3600:\n    pass\n"


def _run(name, serial, out, timeout=None):
    """(seconds, results.json) of one fresh ``patternbench run``; (None, None) where it
    took longer than ``timeout`` seconds and was ended."""
    cmd = [sys.executable, "-m", "scenarios.cli", "run", name, "--out", str(out), "--quiet"]
    t0 = time.perf_counter()
    try:
        subprocess.run(cmd + (["--serial"] if serial else []), check=True, cwd=ROOT,
                       stdout=subprocess.DEVNULL, env=dict(os.environ, MPLBACKEND="Agg"),
                       timeout=timeout)
    except subprocess.TimeoutExpired:
        return None, None
    wall = time.perf_counter() - t0
    with open(Path(out) / "results.json") as fh:
        return wall, json.load(fh)


def _row(name, serial, busy, repeat, keep, timeout=None):
    walls, last = [], None
    for _ in range(repeat):
        with tempfile.TemporaryDirectory() as out:
            wall, last = _run(name, serial, out, timeout)
            if wall is None:
                return {"scenario": name, "serial": serial, "busy": busy, "median": None,
                        "walls": walls, "timed_out_after": timeout, "certified": None,
                        "chain_fixed_T_ratio": None, "claims_as_committed": None,
                        "claim_differences": []}
            walls.append(wall)
            if keep and busy:
                dest = Path(keep) / name
                dest.mkdir(parents=True, exist_ok=True)
                shutil.copyfile(Path(out) / "results.json", dest / "results.json")
    with open(ROOT / "docs" / "data" / "runs" / name / "results.json") as fh:
        ref = json.load(fh)
    diffs = differences(claims(ref), claims(last), skip=lambda _k: False)
    chain = (last.get("chi") or {}).get("chain", {}).get("chain_fixed_T", {})
    return {"scenario": name, "serial": serial, "busy": busy, "median": statistics.median(walls),
            "walls": walls, "certified": len(certified_rungs(last)),
            "chain_fixed_T_ratio": chain.get("ratio_to_own_threshold"),
            "claims_as_committed": not diffs, "claim_differences": diffs[:10]}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="paper_3x3,stripes_7x7")
    ap.add_argument("--loaded-only", default="checkerboard_7x7",
                    help="scenarios run beside the busy processes only, without --serial")
    ap.add_argument("--busy", type=int, default=2)
    ap.add_argument("--repeat", type=int, default=3,
                    help="runs per row of paper_3x3 (the 7 x 7 grids: one)")
    ap.add_argument("--timeout", type=float, help="end a run after this many seconds")
    ap.add_argument("--keep", help="keep each loaded run's results.json in DIR/SCENARIO/")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    plan = [(n, s, b) for n in filter(None, args.scenarios.split(","))
            for b in (0, args.busy) for s in (False, True)]
    plan += [(n, False, args.busy) for n in filter(None, args.loaded_only.split(","))]
    rows = []
    for name, serial, busy in plan:
        hogs = [subprocess.Popen([sys.executable, "-c", _BUSY]) for _ in range(busy)]
        try:
            rows.append(_row(name, serial, busy, args.repeat if name == "paper_3x3" else 1,
                             args.keep, args.timeout))
        finally:
            for h in hogs:
                h.kill()
                h.wait()
        r = rows[-1]
        said = (f"ended after {args.timeout:g} s" if r["median"] is None else
                f"median {r['median']:7.1f} s, {r['certified']} certified, chain_fixed_T "
                f"{r['chain_fixed_T_ratio']}, claims as committed: {r['claims_as_committed']}")
        print(f"{name:18s} {'--serial' if serial else 'default ':8s} busy {busy}: {said}",
              flush=True)
        if args.json:
            write_rows(args.json, rows)


if __name__ == "__main__":
    main()
