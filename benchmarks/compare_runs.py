"""Compare two runs' results.json: the same certified rungs and the same numbers, seconds apart.

    python -m benchmarks.compare_runs docs/data/runs/stripes_7x7/results.json out/results.json

Every number is compared relative to its size (``--rtol``, 1e-6 by default), every string
and flag exactly, except what a run's clock, load or BLAS thread count may change:

- the keys that hold seconds, and the reasons' text (which quotes seconds and levels);
- the rounding diagnostics (residuals, rounding levels, margins, gaps, violations): they
  measure rounding, and the thread count reorders BLAS sums. The chi ladder's
certified rungs and their chi are listed apart, since they are the run's claims. Exit
status 0 where the two agree, 1 where they differ (each difference on one line); a key only
one of them has is noted, not counted.
"""

import argparse
import json
import math
import sys

__all__ = ["differences", "certified_rungs", "main"]

#: Keys whose values a run's clock or load may change.
_TIMED = ("seconds", "seconds_total", "reason", "why", "stopped", "detail", "note",
          "worker_warm_up_seconds", "scenario_file")


#: Parts of the names of rounding diagnostics.
_ROUNDING = ("level", "residual", "relative_gap", "violation", "stationarity", "margin",
             "error", "cond", "decrement", "gap_bound", "defect", "mismatch")


def _timed(key):
    k = str(key)
    return (k in _TIMED or "seconds" in k or k.endswith("_reason") or k.endswith("_why")
            or any(r in k for r in _ROUNDING))


def differences(a, b, rtol=1e-6, path=""):
    """Every place where ``a`` and ``b`` (parsed results.json) differ, as 'path: a != b'
    lines, outside the keys that hold seconds or reasons."""
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if _timed(k):
                continue
            p = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                out.append(f"{p}: key only in {'the first' if k in a else 'the second'}")
                continue
            out += differences(a[k], b[k], rtol, p)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} entries != {len(b)}"]
        for i, (x, y) in enumerate(zip(a, b)):
            out += differences(x, y, rtol, f"{path}[{i}]")
        return out
    num = (int, float)
    if (isinstance(a, num) and isinstance(b, num) and not isinstance(a, bool)
            and not isinstance(b, bool)):
        if math.isnan(a) and math.isnan(b) or a == b:
            return []
        if math.isclose(a, b, rel_tol=rtol, abs_tol=0.0):
            return []
        return [f"{path}: {a!r} != {b!r}"]
    return [] if a == b else [f"{path}: {a!r} != {b!r}"]


def certified_rungs(d):
    """{rung: chi} of the chi ladder's certified rungs of one results.json."""
    chi = d.get("chi") or {}
    cert = chi.get("certified") or {}
    return {k: chi.get(k) for k, v in sorted(cert.items()) if v}


def main(argv=None):
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("first")
    p.add_argument("second")
    p.add_argument("--rtol", type=float, default=1e-6)
    args = p.parse_args(argv)
    with open(args.first) as fa, open(args.second) as fb:
        a, b = json.load(fa), json.load(fb)
    ca, cb = certified_rungs(a), certified_rungs(b)
    print(f"certified rungs: {len(ca)} and {len(cb)}")
    found = differences(a, b, args.rtol)
    keys = [x for x in found if x.endswith(("only in the first", "only in the second"))]
    diffs = [x for x in found if x not in keys]
    for line in keys:      # a key one version of the schema has and the other not
        print("note:", line)
    for line in diffs:
        print(line)
    print("the same values" if not diffs else f"{len(diffs)} differences")
    return 0 if not diffs else 1


if __name__ == "__main__":
    sys.exit(main())
