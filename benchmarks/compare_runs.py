"""Compare two runs' results.json: the same claims, whatever the clock, load or thread count.

    python -m benchmarks.compare_runs docs/data/runs/stripes_7x7/results.json out/results.json

The claims are what a run asserts (:func:`claims`): every rung's chi, effective gain,
certificate and ratio to the threshold, each chain's links and ratio, each certificate's
verdict and point, the co-designs' own thresholds, the exact threshold and its proven
bracket, and the centralized optimum. Numbers are compared relative to their size
(``--rtol``, 1e-6 by default), the rest exactly. Exit status 0 where the claims agree, 1
where they differ (each difference on one line).

``--all`` compares every value instead, apart from what measures time or rounding (seconds,
reasons, residuals, rounding levels, margins, gaps): those move with the BLAS thread count,
which reorders sums. A key only one of the two has is noted, not counted.
"""

import argparse
import json
import math
import sys

__all__ = ["claims", "differences", "certified_rungs", "main"]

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


def differences(a, b, rtol=1e-6, path="", skip=_timed):
    """Every place where ``a`` and ``b`` (parsed results.json) differ, as 'path: a != b'
    lines, outside the keys ``skip`` names (by default those that hold seconds, reasons or
    rounding diagnostics)."""
    out = []
    if isinstance(a, dict) and isinstance(b, dict):
        for k in sorted(set(a) | set(b), key=str):
            if skip(k):
                continue
            p = f"{path}.{k}" if path else str(k)
            if k not in a or k not in b:
                out.append(f"{p}: key only in {'the first' if k in a else 'the second'}")
                continue
            out += differences(a[k], b[k], rtol, p, skip)
        return out
    if isinstance(a, list) and isinstance(b, list):
        if len(a) != len(b):
            return [f"{path}: {len(a)} entries != {len(b)}"]
        for i, (x, y) in enumerate(zip(a, b)):
            out += differences(x, y, rtol, f"{path}[{i}]", skip)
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


#: The chi ladder's columns that are claims.
_RUNG_COLUMNS = ("certified", "effective_gain", "ratio_to_exact_threshold")


def claims(d):
    """{path: value} of what one results.json claims (see the module docstring)."""
    out = {}
    chi = d.get("chi") or {}
    for k in (chi.get("certified") or {}):
        out[f"chi.{k}"] = chi.get(k)
        for col in _RUNG_COLUMNS:
            out[f"chi.{col}.{k}"] = (chi.get(col) or {}).get(k)
    for k, c in (chi.get("chain") or {}).items():
        for f in ("links", "ratio_to_own_threshold", "covered_to"):
            out[f"chi.chain.{k}.{f}"] = c.get(f)
    for k, c in (chi.get("certificate") or {}).items():
        for f in ("holds", "point"):
            out[f"chi.certificate.{k}.{f}"] = c.get(f)
    for k, c in (chi.get("codesign_thresholds") or {}).items():
        out[f"chi.codesign_thresholds.{k}.threshold"] = c.get("threshold")
    ob = d.get("observer") or {}
    for f in ("exact_threshold", "threshold_bracket", "threshold_bracket_proven", "chi_used"):
        out[f"observer.{f}"] = ob.get(f)
    ce = d.get("centralized") or {}
    for f in ("cost_analytic", "p_predicted"):
        out[f"centralized.{f}"] = ce.get(f)
    return out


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
    p.add_argument("--all", action="store_true", help="every value, not only the claims")
    args = p.parse_args(argv)
    with open(args.first) as fa, open(args.second) as fb:
        a, b = json.load(fa), json.load(fb)
    ca, cb = certified_rungs(a), certified_rungs(b)
    print(f"certified rungs: {len(ca)} and {len(cb)}")
    found = (differences(a, b, args.rtol) if args.all
             else differences(claims(a), claims(b), args.rtol, skip=lambda _k: False))
    keys = [x for x in found if x.endswith(("only in the first", "only in the second"))]
    diffs = [x for x in found if x not in keys]
    for line in keys:      # a key one version of the schema has and the other not
        print("note:", line)
    for line in diffs:
        print(line)
    what = "values" if args.all else "claims"
    print(f"the same {what}" if not diffs else f"{len(diffs)} differences in the {what}")
    return 0 if not diffs else 1


if __name__ == "__main__":
    sys.exit(main())
