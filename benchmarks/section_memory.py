"""Benchmark: seconds and peak memory of each section against n, on the size study's grids.

Each grid (the bundled ``stripes_grid`` at rows = cols = k) runs in a fresh process, so that
one grid's freed memory cannot hide the next one's peak; there its sections run one after
the other in this order, in one process, BLAS on one thread. A thread samples the process's
resident set every 20 ms: a section's ``peak_bytes`` is the largest resident set seen while
it ran, ``added_bytes`` that minus the set at its start (what the section itself needed on
top of the imports and of the sections before it). ``max_rss_bytes`` is the process's
lifetime peak from the kernel (getrusage), which bounds every sample.

    python -m benchmarks.section_memory [--sizes 3,5,7,10]
        [--sections core,observer,chi,finite_horizon] [--json F]
"""

import argparse
import json
import resource
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

from .common import write_rows

SECTION_ORDER = ("core", "observer", "chi", "finite_horizon")


class _Sampler:
    """The largest resident set seen since :meth:`reset`, sampled every ``dt`` seconds."""

    def __init__(self, dt=0.02):
        import psutil
        self._proc, self._dt, self.peak = psutil.Process(), dt, 0
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)

    def rss(self):
        return self._proc.memory_info().rss

    def _run(self):
        while not self._stop.is_set():
            self.peak = max(self.peak, self.rss())
            time.sleep(self._dt)

    def reset(self):
        self.peak = self.rss()
        return self.peak

    def __enter__(self):
        self._thread.start()
        return self

    def __exit__(self, *exc):
        self._stop.set()
        self._thread.join()


def _one_grid(k, sections):
    """Run the sections of the k x k grid here; the row of each section."""
    from threadpoolctl import threadpool_limits

    from scenarios import parse_scenario
    from scenarios.loader import resolve_scenario
    from scenarios.sections import (chi_section, core_section, finite_horizon_section,
                                    observer_section)
    data = tomllib.loads(Path(resolve_scenario("stripes_grid")).read_text())
    data["graph"].update(rows=k, cols=k)
    sc = parse_scenario(data, f"stripes_grid {k}x{k}")
    out, done = [], {}
    calls = {"core": lambda: core_section(sc),
             "observer": lambda: observer_section(sc, done["core"]),
             "chi": lambda: chi_section(sc, done["core"], done["observer"]),
             "finite_horizon": lambda: finite_horizon_section(sc, done["core"])}
    with threadpool_limits(limits=1), _Sampler() as sampler:
        for name in SECTION_ORDER:
            if name not in sections and not (name == "observer" and "chi" in sections):
                continue
            start = sampler.reset()
            t0 = time.perf_counter()
            done[name] = calls[name]()
            secs = time.perf_counter() - t0
            peak = max(sampler.peak, sampler.rss())
            out.append({"rows": k, "cols": k, "n": sc.problem.n, "m": sc.problem.m,
                        "size": sc.problem.m * sc.problem.N, "section": name,
                        "seconds": secs, "peak_bytes": peak, "added_bytes": peak - start})
    maxrss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
    for r in out:
        r["max_rss_bytes"] = maxrss
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="3,5,7,10", help="grid sides k (k x k grids)")
    ap.add_argument("--sections", default=",".join(SECTION_ORDER))
    ap.add_argument("--json")
    ap.add_argument("--one", type=int, help=argparse.SUPPRESS)   # the child process
    args = ap.parse_args()
    sections = tuple(s for s in args.sections.split(",") if s)
    if args.one is not None:
        print(json.dumps(_one_grid(args.one, sections)))
        return
    rows = []
    for k in (int(x) for x in args.sizes.split(",")):
        cmd = [sys.executable, "-m", "benchmarks.section_memory", "--one", str(k),
               "--sections", ",".join(sections)]
        res = subprocess.run(cmd, capture_output=True, text=True, check=True)
        got = json.loads(res.stdout.strip().splitlines()[-1])
        for r in got:
            print(f"{k:2d} x {k:<2d} n = {r['n']:3d}, m(n+m) = {r['size']:4d}  {r['section']:15s}"
                  f"{r['seconds']:8.1f} s  peak {r['peak_bytes'] / 2**30:6.2f} GiB  added "
                  f"{r['added_bytes'] / 2**30:6.2f} GiB", flush=True)
        rows += got
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
