"""The runs the docs quote: ``patternbench run NAME --no-report`` of bundled scenarios, kept.

Each run writes ``docs/data/runs/NAME/results.json`` (the run's own file) and ``meta.json``
(date, machine, command, wall seconds). :mod:`benchmarks.render_docs` renders the docs'
tables and values from them.

    python -m benchmarks.doc_runs [--scenarios paper_3x3,stripes_7x7] [--out docs/data/runs]
    python -m benchmarks.doc_runs --scenarios scenarios/files/large/stripes_10x10.toml
"""

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from scenarios import bundled_scenarios

from .common import machine_meta

ROOT = Path(__file__).resolve().parents[1]


def run_one(name, out):
    """``patternbench run NAME --no-report --quiet --out OUT/NAME`` and its meta.json; NAME
    is a bundled scenario or a scenario file (its folder then named by the file's stem)."""
    folder = Path(out) / Path(name).stem
    cmd = [sys.executable, "-m", "scenarios.cli", "run", name, "--no-report", "--quiet",
           "--out", str(folder)]
    t0 = time.perf_counter()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    wall = time.perf_counter() - t0
    meta = machine_meta(f"patternbench run {name} --no-report")
    meta.update(wall_seconds=wall, exit_code=proc.returncode)
    (folder / "meta.json").write_text(json.dumps(meta, indent=1) + "\n")
    return proc.returncode, wall


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default=",".join(bundled_scenarios()))
    ap.add_argument("--out", default=str(ROOT / "docs" / "data" / "runs"))
    args = ap.parse_args()
    for name in args.scenarios.split(","):
        code, wall = run_one(name, args.out)
        print(f"{name}: exit {code}, {wall:.1f} s", flush=True)


if __name__ == "__main__":
    main()
