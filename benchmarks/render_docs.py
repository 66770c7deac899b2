"""Render benchmark JSON outputs (``--json``) as the generated tables of docs/benchmarks.md.

    python -m benchmarks.render_docs lmi_solvers.json run_times.json [--docs docs/benchmarks.md]

Each table is stamped with the date, machine and command stored in its JSON file, and
replaces the text between ``<!-- generated: NAME -->`` and ``<!-- end: NAME -->``.
"""

import argparse
import json
import re
from pathlib import Path


def _stamp(meta):
    return (f"Measured {meta['date']} on a {meta.get('cores', '?')}-core {meta.get('machine', '?')} "
            f"machine (Python {meta.get('python', '?')}), BLAS on one thread: `{meta['command']}`")


def lmi_solvers(doc):
    rows = doc["rows"]
    out = [_stamp(doc["meta"]), "",
           "| scenario | m(n+m) | rung | solver | seconds (median) | ratio to the default | chi | certified |",
           "|---|---|---|---|---|---|---|---|"]
    for r in rows:
        chi = "n/a" if r["chi"] is None else f"{r['chi']:.10g}"
        out.append(f"| {r['scenario']} | {r['size']} | {r['rung']} | {r['solver']} | "
                   f"{r['seconds']:.3g} | {r['ratio_to_default']:.3g} | {chi} | "
                   f"{'yes' if r['certified'] else 'no'} ({r['status']}) |")
    return "\n".join(out)


def run_times(doc):
    rows = doc["rows"]
    secs = sorted({k for r in rows for k in r["seconds"]},
                  key=["core", "observer", "chi", "finite_horizon"].index)
    out = [_stamp(doc["meta"]), "", "| scenario | mode | " + " | ".join(secs)
           + " | wall | wall / serial |", "|---|---|" + "---|" * (len(secs) + 2)]
    serial = {r["scenario"]: r["total"] for r in rows if r.get("mode", "serial") == "serial"}
    for r in rows:
        ratio = r["total"] / serial[r["scenario"]] if r["scenario"] in serial else None
        out.append(f"| {r['scenario']} | {r.get('mode', 'serial')} | "
                   + " | ".join(f"{r['seconds'].get(k, 0):.1f}" for k in secs)
                   + f" | {r['total']:.1f} | "
                   + ("–" if ratio is None else f"{ratio:.2f}") + " |")
    out += ["", "In the `dask` rows the finite-horizon seconds are the worker's, spent while the "
                "observer and chi sections ran; the chi seconds include the per-leader co-design "
                "the worker ran after it."]
    return "\n".join(out)


def study_scaling(doc):
    out = [_stamp(doc["meta"]), "", "| workers | wall seconds | sum of the points' seconds | "
           "parallel efficiency |", "|---|---|---|---|"]
    for r in doc["rows"]:
        out.append(f"| {r['workers']} | {r['wall']:.1f} | {r['sum_of_points']:.1f} | "
                   f"{r['efficiency']:.2f} |")
    if len(doc["rows"]) > 1:
        a, b = doc["rows"][0], doc["rows"][-1]
        out += ["", f"Speed-up from {a['workers']} to {b['workers']} workers: "
                    f"{a['wall'] / b['wall']:.2f} (the walls include the cluster's start)."]
    return "\n".join(out)


RENDER = {"lmi_solvers": lmi_solvers, "run_times": run_times, "study_scaling": study_scaling}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("files", nargs="+")
    ap.add_argument("--docs", default="docs/benchmarks.md")
    args = ap.parse_args()
    text = Path(args.docs).read_text()
    for f in args.files:
        name = Path(f).stem
        table = RENDER[name](json.loads(Path(f).read_text()))
        block = f"<!-- generated: {name} -->\n{table}\n<!-- end: {name} -->"
        pat = re.compile(rf"<!-- generated: {name} -->.*?<!-- end: {name} -->", re.S)
        text = pat.sub(lambda _m: block, text) if pat.search(text) else text + "\n" + block + "\n"
    Path(args.docs).write_text(text)


if __name__ == "__main__":
    main()
