"""Benchmark: a study's wall time against the sum of its points' own times, on 1 and 2 workers.

The parallel efficiency is (sum of point seconds) / (workers x wall seconds); 1 means no
overhead. Runs the same study twice per worker count in fresh folders (so nothing resumes),
BLAS pinned to one thread per worker.

    python -m benchmarks.study_scaling [--base stripes_grid] [--sections core,observer]
        [--points 8] [--workers 1,2] [--json F]
"""

import argparse
import csv
import io
import json
import tempfile
import time
from pathlib import Path

from scenarios.studies import load_study, run_study

from .common import write_rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", default="stripes_grid")
    ap.add_argument("--sections", default="core,observer",
                    help="the points' sections (each point should take seconds, not the "
                         "cluster's start)")
    ap.add_argument("--points", type=int, default=8)
    ap.add_argument("--workers", default="1,2")
    ap.add_argument("--json")
    args = ap.parse_args()
    rs = [round(0.25 * 2 ** (k / 2), 6) for k in range(args.points)]
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        sfile = Path(tmp) / "s.toml"
        sections = ", ".join(f'"{s}"' for s in args.sections.split(","))
        sfile.write_text(f'name = "scaling"\nbase = "{args.base}"\nsections = [{sections}]\n'
                         f'[grid]\n"system.r" = {rs}\n')
        study = load_study(sfile)
        for w in (int(x) for x in args.workers.split(",")):
            out = Path(tmp) / f"w{w}"
            t0 = time.perf_counter()
            run_study(study, out, workers=w, quiet=True)
            wall = time.perf_counter() - t0
            table = io.StringIO((out / "study.csv").read_text())
            secs = sum(float(r["seconds"]) for r in csv.DictReader(table))
            warm = max(json.loads((out / "study.json").read_text())
                       ["worker_warm_up_seconds"].values())
            eff = secs / (w * wall)
            rows.append({"workers": w, "wall": wall, "sum_of_points": secs, "efficiency": eff,
                         "warm_up": warm, "efficiency_after_warm_up": secs / (w * (wall - warm))})
            print(f"{w} worker(s): wall {wall:.1f} s, points {secs:.1f} s, warm-up {warm:.1f} s, "
                  f"efficiency {eff:.2f} (with the cluster's start and the warm-up), "
                  f"{rows[-1]['efficiency_after_warm_up']:.2f} after the warm-up", flush=True)
    if len(rows) > 1:
        print(f"speed-up {rows[0]['wall'] / rows[-1]['wall']:.2f} from {rows[0]['workers']} to "
              f"{rows[-1]['workers']} workers")
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
