"""Render every generated block of README.md and docs/*.md from the committed data.

    python -m benchmarks.render_docs            # rewrite the generated blocks
    python -m benchmarks.render_docs --check    # exit 1 when a doc differs from its data

The data are the runs of :mod:`benchmarks.doc_runs` (``docs/data/runs/NAME/results.json``,
each with its ``meta.json``) and the benchmarks' ``--json`` files (``docs/data/bench/``).
Two kinds of marker are rendered, both invisible in the rendered Markdown:

- a table or paragraph, ``<!-- generated: NAME [ARG] -->`` ... ``<!-- end: NAME -->``, by
  the renderer ``NAME`` of :data:`RENDER` (``ARG``: a scenario, where it takes one);
- one value in running text, ``<!-- v RUN PATH FORMAT -->`` ... ``<!-- /v -->``: the entry
  at the dotted ``PATH`` of run ``RUN``'s results.json, formatted by ``FORMAT`` (a Python
  format spec; ``%`` takes a fraction as a percentage); ``PATH`` may start with ``meta.``
  for the run's meta.json. ``RUN`` ``bench:NAME`` reads benchmark NAME's committed
  ``--json`` output instead (``rows.-1`` is its last row). ``RUN`` ``code:MODULE.NAME``
  reads a default from the code: the attribute NAME of MODULE (a dataclass is taken with
  its defaults), then ``PATH`` within it (``-`` for the value itself, an integer for an
  entry of a tuple), so that a setting quoted in prose is the one the code uses.

Prose stays prose: only what a run, a benchmark or a default of the code says is generated.
"""

import argparse
import io
import json
import re
import sys
from functools import lru_cache
from pathlib import Path

from lmi.ladder.consensus_lyapunov import KEY as CONSENSUS_KEY
from lmi.ladder import RUNG_KEYS

ROOT = Path(__file__).resolve().parents[1]
DATA = ROOT / "docs" / "data"
DOCS = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

_BLOCK = re.compile(r"<!-- generated: (?P<name>[a-z_0-9]+)(?: (?P<arg>[A-Za-z_0-9]+))? -->\n"
                    r"(?P<body>.*?)<!-- end: (?P=name) -->", re.S)
_VALUE = re.compile(r"<!-- v (?P<run>\S+) (?P<path>\S+) (?P<fmt>\S+) -->(?P<text>.*?)<!-- /v -->")


class DataError(KeyError):
    """A marker names data that the committed files do not hold."""


@lru_cache(maxsize=None)
def run(name):
    """The committed results.json of run ``name``, with its meta.json under ``meta``."""
    folder = DATA / "runs" / name
    try:
        d = json.loads((folder / "results.json").read_text())
        d["meta"] = json.loads((folder / "meta.json").read_text())
    except FileNotFoundError as exc:
        raise DataError(f"no committed run {name!r} ({exc.filename}); "
                        f"python -m benchmarks.doc_runs --scenarios {name}") from None
    return d


@lru_cache(maxsize=None)
def bench(name):
    """The committed ``--json`` output of a benchmark."""
    try:
        return json.loads((DATA / "bench" / f"{name}.json").read_text())
    except FileNotFoundError:
        raise DataError(f"no committed benchmark data docs/data/bench/{name}.json") from None


def code_default(name, path="-"):
    """A default of the code: attribute ``name`` (``module.attr``) of the module, a dataclass
    with its defaults, then the dotted ``path`` in it (``-``: the value itself)."""
    import dataclasses
    import importlib
    module, _, attr = name.rpartition(".")
    try:
        v = getattr(importlib.import_module(module), attr)
    except (ImportError, AttributeError):
        raise DataError(f"no code default {name!r}") from None
    if isinstance(v, type) and dataclasses.is_dataclass(v):
        v = v()
    if path == "-":
        return v
    for part in path.split("."):
        if isinstance(v, (tuple, list)) and part.isdigit() and int(part) < len(v):
            v = v[int(part)]
            continue
        if not hasattr(v, part):
            raise DataError(f"no entry {path!r} in {name} (at {part!r})")
        v = getattr(v, part)
    return v


def lookup(d, path):
    """The entry at a dotted path (integers index lists)."""
    for part in path.split("."):
        if isinstance(d, list):
            d = d[int(part)]
        elif isinstance(d, dict) and part in d:
            d = d[part]
        else:
            raise DataError(f"no entry {path!r} (at {part!r})")
    return d


def fmt(v, spec=".4g"):
    """One rounding rule for every generated number: ``format(v, spec)``; None as "n/a",
    booleans as yes/no, ``%`` specs on fractions."""
    if v is None:
        return "n/a"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, (int, float)):
        if spec.endswith("%"):
            return format(100 * v, spec[:-1]) + " %"
        return format(v, spec)
    return str(v)


def _table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    # a pipe inside a cell is escaped the GFM way, so that "||T||" stays as written
    out += ["| " + " | ".join(str(c).replace("|", "\\|") for c in r) + " |" for r in rows]
    return "\n".join(out)


def _stamp(meta):
    # the command as it is typed at the repository's root, wherever the data were written from
    command = re.sub(r"\S*/(docs/data/\S+)", r"\1", meta["command"])
    return (f"Measured {meta['date']} on a {meta.get('cores', '?')}-core "
            f"{meta.get('machine', '?')} machine (Python {meta.get('python', '?')}): "
            f"`{command}`")


def _run_stamp(*names):
    metas = [run(n)["meta"] for n in names]
    dates = sorted({m["date"] for m in metas})
    m = metas[0]
    return (f"From `patternbench run NAME --no-report` ({', '.join(names)}), measured "
            f"{' to '.join(dates[::max(len(dates) - 1, 1)])} on a {m.get('cores', '?')}-core "
            f"{m.get('machine', '?')} machine; data in docs/data/runs/.")


# --- renderers of the runs ---------------------------------------------------------------

def paper_headline(_arg=None):
    """The README's headline: the claims of Section 5 against paper_3x3."""
    d = run("paper_3x3")
    c, o, dist, chi = d["centralized"], d["observer"], d["distributed"], d["chi"]
    ric = d["riccati"]
    holds = all(a["holds"] for a in d["assumptions"].values())
    lo, hi = dist["p_range_over_observer_box"]
    rows = [
        ("λ₂(L₁) of the 7-leader path", "0.198",
         f"{fmt(d['graph']['lambda2_leader_graph'], '.6f')} (= 2 − 2cos(π/7))", "holds"),
        ("Assumptions 1–3, 5", "hold", "all hold" if holds else "some fail",
         "holds" if holds else "differs"),
        ("\"an arbitrarily chosen\" PSD solution of (7)", "–",
         ("the PSD solution is unique" if ric["unique_psd"] else "several PSD solutions")
         + f" (relative residual {fmt(ric['relative_residual'], '.1e')})",
         "the choice does not matter" if ric["unique_psd"] else "it matters"),
        ("centralized limit x₁ ≈ 3.3", "3.3",
         f"p = {fmt(c['p_predicted'], '.9g')}, predicted = simulated (modal solution and "
         "block exponential)", "**differs**"),
        ("χ = 3211 \"following (16)\"", "3211",
         f"(16) evaluates to {fmt(o['chi_paper_bound'], '.5g')}; the exact threshold of Ŵ(χ) "
         f"is {fmt(o['exact_threshold'], '.4g')}", "**differs**"),
        ("χ = 3211 stabilizes the observer", "yes",
         f"spectral abscissa {fmt(o['paper_printed_chi_abscissa'], '.3f')} at χ = 3211",
         "holds" if o["paper_printed_chi_abscissa"] < 0 else "differs"),
        ("distributed limit ≈ 15.0", "15.0",
         f"{fmt(dist['p_simulated'], '.6g')} for the seeded x̂(0); over x̂(0) ∈ [−5, 5]^"
         f"{d['graph']['m'] * (d['graph']['n'] + d['graph']['m'])} the limit spans "
         f"[{fmt(lo, '.4g')}, {fmt(hi, '.4g')}]",
         "not checkable (x̂(0) not printed); 15.0 is "
         + ("reachable" if dist["paper_printed_p_reachable_in_box"] else "not reachable")),
        ("tightest certified χ (Lyapunov chain, paper T)", "–",
         f"{fmt(chi['chain_fixed_T'], '.5g')}, "
         f"{fmt(chi['ratio_to_exact_threshold']['chain_fixed_T'], '.4g')}× the exact threshold",
         "–")]
    return _table(("claim (Section 5)", "paper", "workbench", "verdict"), rows) + "\n\n" \
        + _run_stamp("paper_3x3")


def finite_horizon_paper(_arg=None):
    """paper_3x3's uniform and graded shooting against the Riccati ODE, by horizon."""
    d = run("paper_3x3")
    rows = []
    for s in d["optimality"]["shooting_intervals_needed"]:
        uni = [r for r in d["finite_horizon"] if r["Tf"] == s["Tf"]
               and r["method"] == "multiple_shooting" and r["solver"] == "riccati"]
        rows.append((fmt(s["Tf"], "g"), f"{uni[0]['intervals']}: {fmt(uni[0]['relative_gap'], '.1e')}"
                     if uni else "n/a", s["intervals"], fmt(s["relative_gap"], ".1e")))
    return _table(("T_f", "uniform mesh: intervals, gap", "graded intervals", "graded gap"),
                  rows) + "\n\n" + _run_stamp("paper_3x3")


def ladder(name):
    """Every rung of the chi ladder of run ``name``."""
    d = run(name)
    chi = d["chi"]
    if chi.get("status") == "not_applicable":
        return f"The χ ladder of {name} is not applicable: {chi['reason']}."
    own = {f"chain_{k}": v["threshold"] for k, v in chi["codesign_thresholds"].items()}
    own.update({k: v["threshold"] for k, v in chi["codesign_thresholds"].items()})
    thr = chi["exact_threshold"]
    rows = []
    fixed_T = ("lmi_schur", "lmi_fixed_T", CONSENSUS_KEY, "chain_fixed_T")
    for k in [k for k in RUNG_KEYS if k in chi["certified"]]:
        cert = chi["certified"][k]
        own_thr = own.get(k, thr if k in fixed_T else None)
        rows.append((k, fmt(chi[k], ".6g"), fmt(chi["effective_gain"][k], ".4g"),
                     "closed form" if cert is None else fmt(cert), chi["solver"][k] or "–",
                     fmt(chi["seconds"][k], ".3g"),
                     fmt(chi["ratio_to_exact_threshold"][k], ".4g"),
                     fmt(chi[k] / own_thr if chi[k] is not None and own_thr else None, ".4g")))
    return _table(("rung", "χ", "effective gain", "certified", "solver", "seconds",
                   f"ratio to the threshold {fmt(thr, '.6g')}",
                   "ratio to its own design's threshold"), rows) + "\n\n" + _run_stamp(name)


def grids_distributed(_arg=None):
    """Theorem 3's limit against its simulation on the 7 x 7 grids."""
    names = ("stripes_7x7", "checkerboard_7x7")
    rows = []
    for n in names:
        d = run(n)["distributed"]
        rows.append((n, fmt(run(n)["observer"]["chi_used"], ".4g"), fmt(d["p_predicted"], ".12g"),
                     fmt(d["p_simulated"], ".12g"), fmt(d["relative_gap"], ".1e"),
                     fmt(d["prediction_relative_accuracy"], ".1e"),
                     fmt(d["estimation_error_final"], ".1e")))
    return _table(("scenario", "χ (2 × threshold)", "p predicted", "p simulated", "gap",
                   "accuracy bound", "final / initial estimation error"), rows) + "\n\n" \
        + _run_stamp(*names)


def _rows_by(d, Tf, method, solver=None):
    return [r for r in d["finite_horizon"] if r["Tf"] == Tf and r["method"] == method
            and (solver is None or r["solver"] == solver)]


def grid_finite_horizon(name):
    """One 7 x 7 grid's finite-horizon rows, by horizon."""
    d = run(name)
    opt = d["optimality"]
    J = opt["cost_infinite"]
    cols = [o["Tf"] for o in opt["riccati_ode"]]
    need = {s["Tf"]: s for s in opt["shooting_intervals_needed"]}
    orders = {o["Tf"]: o for o in opt["collocation_orders"]}
    line = {
        "(J∞ − J_T)/J∞ (Riccati ODE)": [fmt((J - o["cost"]) / J, ".2g") for o in opt["riccati_ode"]],
        "J_T trusted": [o["method"].replace("_", " ") for o in opt["riccati_ode"]],
        "uniform shooting: gap": [fmt(_rows_by(d, T, "multiple_shooting", "riccati")[0]
                                      ["relative_gap"], ".1e") for T in cols],
        "graded intervals needed": [need[T]["intervals"] for T in cols],
        "graded gap": [fmt(need[T]["relative_gap"], ".1e") for T in cols],
        "graded row, seconds": [fmt(_rows_by(d, T, "multiple_shooting_graded")[0]["seconds"], ".2g")
                                for T in cols],
        "Radau-3 ladder: intervals": ["/".join(map(str, orders[T]["intervals"])) for T in cols],
        "observed orders": [", ".join(fmt(x, ".3g") for x in orders[T]["observed_orders"])
                            for T in cols],
        "HPIPM re-solve of one mesh: difference": [
            fmt((orders[T].get("cross_check") or {}).get("relative_difference"), ".1e")
            for T in cols]}
    rows = [(k, *v) for k, v in line.items()]
    return _table((f"{name}, T_f", *[fmt(T, "g") for T in cols]), rows) + "\n\n" \
        + _run_stamp(name)


def run_summary(_arg=None):
    """Each bundled run: exit code, wall seconds, sections' seconds, rows and certified rungs."""
    rows = []
    for folder in sorted((DATA / "runs").iterdir()):
        d = run(folder.name)
        m, s = d["meta"], d["seconds"]
        fh = d.get("finite_horizon") or []
        solved = sum(r["status"] == "solved" for r in fh)
        chi = d.get("chi") or {}
        cert = [k for k, v in (chi.get("certified") or {}).items() if v]
        rows.append((folder.name, m["exit_code"], fmt(m["wall_seconds"], ".3g"),
                     " / ".join(fmt(s.get(k), ".3g") for k in ("core", "observer", "chi",
                                                                "finite_horizon")),
                     f"{solved} of {len(fh)}", len(cert)))
    return _table(("scenario", "exit", "wall s", "core / observer / chi / finite horizon s",
                   "finite-horizon rows solved", "certified χ rungs"), rows)


def grids_ladder_summary(_arg=None):
    """The tightest certified effective gain of each design on the 7 x 7 grids."""
    rows = []
    for n in ("stripes_7x7", "checkerboard_7x7"):
        chi = run(n)["chi"]
        eff, cert = chi["effective_gain"], chi["certified"]
        best = min((eff[k], k) for k in eff if cert[k] and eff[k] is not None)
        thr_gain = eff["exact_threshold"]
        rows.append((n, fmt(chi["exact_threshold"], ".5g"), fmt(thr_gain, ".4g"),
                     f"{best[1]}: {fmt(best[0], '.4g')}", fmt(best[0] / thr_gain, ".3g"),
                     ", ".join(k for k in cert if cert[k] is False) or "none"))
    return _table(("scenario", "exact threshold (paper T)", "its effective gain",
                   "tightest certified rung", "ratio", "rungs not certified"), rows)


def consensus_rung(_arg=None):
    """The consensus Lyapunov rung of every run with a ladder, against the block-diagonal V's
    closed form of (14) (the paper's Lyapunov matrix, same T)."""
    key = CONSENSUS_KEY
    rows, names = [], []
    for folder in sorted((DATA / "runs").iterdir()):
        chi = run(folder.name).get("chi") or {}
        if key not in (chi.get("certified") or {}) or "ratio_to_exact_threshold" not in chi:
            continue            # no ladder computed (a single leader, or refused)
        names.append(folder.name)
        cert = (chi.get("certificate") or {}).get(key) or {}
        ratio = chi["ratio_to_exact_threshold"]
        rows.append((folder.name, fmt(chi["exact_threshold"], ".6g"), fmt(chi[key], ".6g"),
                     fmt(ratio[key], ".4g"), fmt(ratio["closed_form_fixed_T"], ".4g"),
                     fmt(chi["certified"][key]), cert.get("precision", "–"),
                     fmt(chi["seconds"][key], ".3g")))
    return _table(("scenario", "exact threshold", "certified χ (every χ above)",
                   "ratio to the threshold", "block-diagonal V (14): ratio", "certified",
                   "proof's precision", "seconds"), rows) + "\n\n" + _run_stamp(*names)


def split_chains(_arg=None):
    """Every chain of every run built in the slow-fast split's coordinates."""
    rows, names = [], []
    for folder in sorted((DATA / "runs").iterdir()):
        chi = run(folder.name).get("chi") or {}
        for key, ch in sorted((chi.get("chain") or {}).items()):
            if "split" not in (ch.get("kinds") or {}):
                continue
            names.append(folder.name)
            ratio = ch["ratio_to_own_threshold"]     # chi / the design's threshold
            rows.append((folder.name, key, ch["tail_by"],
                         fmt(ch["tail"] * ratio / ch["covered_to"], ".4g"), fmt(ratio, ".4g"),
                         fmt(ch["links"]), ", ".join(ch.get("precisions") or []) or "–",
                         fmt(ch.get("least_margin_over_level"), ".3g"),
                         fmt(chi["seconds"][key], ".3g")))
    if not rows:
        return "No bundled run builds a chain in the split's coordinates."
    return _table(("scenario", "chain", "tail", "tail / threshold",
                   "certified χ / threshold (every χ above)", "links", "precision",
                   "least margin / level", "seconds"), rows) + "\n\n" + _run_stamp(
        *dict.fromkeys(names))


#: The rungs whose design is chosen with chi (their certified gain against the paper's T).
CODESIGN_RUNGS = ("codesign_common", "codesign_per_leader", "chain_codesign_common",
                  "chain_codesign_per_leader")


def codesign_gain(_arg=None):
    """Every run with a ladder: the co-designs' tightest certified effective gain against the
    paper design's effective gain at its exact threshold."""
    rows, names = [], []
    for folder in sorted((DATA / "runs").iterdir()):
        chi = run(folder.name).get("chi") or {}
        eff, cert = chi.get("effective_gain") or {}, chi.get("certified") or {}
        thr_gain = eff.get("exact_threshold")
        if "ratio_to_exact_threshold" not in chi or not thr_gain:
            continue            # no ladder, or a threshold of 0: no gain to compare with
        names.append(folder.name)
        found = [(eff[k], k) for k in CODESIGN_RUNGS if cert.get(k) and eff.get(k) is not None]
        best = min(found) if found else None
        point = (((chi.get("certificate") or {}).get(best[1]) or {}).get("point", "–")
                 if best else "–")
        solver = (chi.get("solver") or {}).get(best[1]) if best else None
        rows.append((folder.name, fmt(thr_gain, ".4g"),
                     f"{best[1]}: {fmt(best[0], '.4g')}" if best else "none certified",
                     solver or "–", point, fmt(best[0] / thr_gain, ".3g") if best else "n/a"))
    return _table(("scenario", "paper design's gain at its threshold",
                   "tightest certified co-design gain", "solver", "point", "ratio"),
                  rows) + "\n\n" + _run_stamp(*names)


def r_sweep(_arg=None):
    """The bundled r_sweep study: the centralized limit against r and a."""
    import csv
    path = DATA / "studies" / "r_sweep" / "study.csv"
    try:
        rows = list(csv.DictReader(io.StringIO(path.read_text())))
    except FileNotFoundError:
        raise DataError(f"no committed study {path.relative_to(ROOT)}") from None
    rows.sort(key=lambda r: (float(r["system.a"]), float(r["system.r"])))
    return _table(("a", "control weight r", "status", "p (Theorem 1)", "‖P⁻‖"),
                  [(fmt(float(r["system.a"]), "g"), fmt(float(r["system.r"]), ".4g"), r["status"],
                    fmt(float(r["centralized.p_predicted"]), ".7g")
                    if r["centralized.p_predicted"] else "n/a",
                    fmt(float(r["riccati.norm_P"]), ".4g") if r["riccati.norm_P"] else "n/a")
                   for r in rows])


def stripes_sizes(_arg=None):
    """The bundled size study: each grid's threshold, bound (16), fixed-T LMI and ||P-||, and
    the fitted growth exponents of study.json."""
    import csv
    folder = DATA / "studies" / "stripes_sizes"
    try:
        rows = list(csv.DictReader(io.StringIO((folder / "study.csv").read_text())))
        meta = json.loads((folder / "study.json").read_text())
    except FileNotFoundError as exc:
        raise DataError(f"no committed study {exc.filename}") from None

    def num(r, k, spec):
        return fmt(float(r[k]), spec) if r.get(k) else "n/a"
    table = _table(("grid", "n", "m", "status", "exact threshold",
                    "proven ends (relative width)", "chain_fixed_T / threshold",
                    "bound (16)", "lmi_fixed_T", "‖P⁻‖", "seconds"),
                   [(f"{r['graph.rows']} × {r['graph.cols']}", r["graph.n"], r["graph.m"],
                     r["status"], num(r, "observer.exact_threshold", ".4g"),
                     num(r, "observer.threshold_bracket_proof.relative_width", ".1e"),
                     num(r, "chi.ratio_to_exact_threshold.chain_fixed_T", ".3g"),
                     num(r, "observer.chi_paper_bound", ".4g"), num(r, "chi.lmi_fixed_T", ".4g"),
                     num(r, "riccati.norm_P", ".4g"), num(r, "seconds", ".0f")) for r in rows])
    growth = _table(("field", "exponent b in c nᵇ", "prefactor c", "points", "n",
                     "largest log residual"),
                    [(f, fmt(g["exponent"], ".2f"), fmt(g["prefactor"], ".3g"), g["points"],
                      f"{g['n'][0]:.0f} to {g['n'][1]:.0f}", fmt(g["log_residual"], ".2g"))
                     for f, g in meta.get("growth", {}).items()])
    warm = meta.get("worker_warm_up_seconds") or {}
    wall = (f"The study's wall: {fmt(meta['wall_seconds'], '.0f')} s on {len(warm)} "
            f"worker(s), the cluster's start and the warm-up "
            f"({fmt(max(warm.values()) if warm else None, '.0f')} s) included"
            + (f", {meta['points_skipped']} point(s) resumed" if meta.get("points_skipped")
               else "") + ".")
    return "\n".join([table, "", growth, "", wall])


# --- renderers of the benchmarks ------------------------------------------------------------

def section_memory(_arg=None):
    """Seconds and peak memory of each section against the grid's size."""
    doc = bench("section_memory")
    rows = [(f"{r['rows']} × {r['cols']}", r["n"], r["size"], r["section"],
             fmt(r["seconds"], ".1f"), fmt(r["peak_bytes"] / 2**30, ".2f"),
             fmt(r["added_bytes"] / 2**30, ".2f"),
             fmt(r["added_bytes"] / (8.0 * r["size"] ** 2), ".1f"))
            for r in doc["rows"]]
    return _stamp(doc["meta"]) + "\n\n" + _table(
        ("grid", "n", "m(n+m)", "section", "seconds", "peak GiB", "added GiB",
         "added / (8 m(n+m)²)"), rows)

def proofs(_arg=None):
    """chi.certificate of the runs with a ladder: each certified rung's proof."""
    names = ("paper_3x3", "stripes_7x7", "checkerboard_7x7")
    rows = []
    verdict = {True: "proven", False: "disproven", None: "undecided"}
    for name in names:
        for k, c in run(name)["chi"].get("certificate", {}).items():
            rows.append((name, k, c["point"], verdict[c["holds"]], c["precision"],
                         fmt(c["margin"], ".3g"), fmt(c["level"], ".3g"),
                         fmt(c["seconds"], ".2g"), c["lyapunov_matrix"]))
    return _table(("scenario", "rung", "point", "verdict", "precision", "margin", "level",
                   "seconds", "Lyapunov matrix"), rows) + "\n\n" + _run_stamp(*names)


def verification(_arg=None):
    doc = bench("verification")
    def family(r):
        d = r["decades"]
        return (f"skew part 1e{d[0]}–1e{d[1]}" if r["family"] == "skew" else
                f"λ_min ±1e-{d[0]}–1e-{d[1]}")
    rows = [(family(r), r["cases"],
             r["truth_definite"], r["plain_wrong"], r["verdict_wrong"], r["undecided"],
             ", ".join(f"{k} {v}" for k, v in sorted(r["precision"].items())),
             fmt(r["verdict_seconds"] * 1e3, ".3g"), fmt(r["ratio"], ".3g"))
            for r in doc["rows"]]
    return _stamp(doc["meta"]) + "\n\n" + _table(
        ("family", "cases", "definite (exact)", "plain double test wrong", "verdict wrong",
         "undecided", "decided at", "verdict ms (median)", "verdict / plain test"), rows)


def distributed_simulation(_arg=None):
    """The distributed loop's simulation by QZ against the form the run picks."""
    doc = bench("distributed_simulation")

    def form(status):     # "ok, FORM[, what it leaves out] (conditions)"
        return status.split(" (")[0].split(",")[1].strip()
    rows = [(r["scenario"], r["order"], fmt(r["chi"], ".4g"), fmt(r["qz"]["seconds"], ".3g"),
             fmt(r["auto"]["seconds"], ".3g"), form(r["auto"]["status"]),
             fmt(r["ratio"], ".3g"), fmt(r["qz"]["gap"], ".1e"), fmt(r["auto"]["gap"], ".1e"),
             fmt(r["accuracy_bound"], ".1e"))
            for r in doc["rows"]]
    return _stamp(doc["meta"]) + "\n\n" + _table(
        ("scenario", "order mN", "χ", "QZ s", "picked s", "picked form", "QZ / picked",
         "gap QZ", "gap picked", "accuracy bound"), rows)


def lmi_solvers(_arg=None):
    doc = bench("lmi_solvers")
    out = [_stamp(doc["meta"]), "",
           "| scenario | m(n+m) | rung | solver | seconds (median) | ratio to the default "
           "| peak MiB | Newton systems | chi | effective gain | gain / paper design's at "
           "its threshold | certified | proven dual bound | gap |",
           "|---|---|---|---|---|---|---|---|---|---|---|---|---|---|"]
    for r in doc["rows"]:
        out.append(f"| {r['scenario']} | {r['size']} | {r['rung']} | {r['solver']} | "
                   f"{fmt(r['seconds'], '.3g')} | {fmt(r['ratio_to_default'], '.3g')} | "
                   f"{fmt(r.get('peak_mib'), '.3g')} | {fmt(r.get('newton_systems'))} | "
                   f"{fmt(r['chi'], '.10g')} | {fmt(r.get('effective_gain'), '.4g')} | "
                   f"{fmt(r.get('gain_ratio'), '.3g')} | {fmt(r['certified'])} "
                   f"({r['status']}) | {fmt(r.get('dual_bound'), '.10g')} | "
                   f"{fmt(r.get('gap'), '.2g')} |")
    return "\n".join(out)


def newton_cg(_arg=None):
    doc = bench("newton_cg")
    cap = doc.get("maxiter")

    def count(v):
        return ("indefinite block" if v is None else f"> {cap}" if cap and v > cap else v)
    rows = [(r["scenario"], r["iteration"], fmt(r["relative_gap"], ".1e"),
             fmt(r["condition"], ".1e"), count(r["jacobi"]), count(r["block_jacobi"]),
             count(r["low_rank"]), r["low_rank_r"])
            for r in doc["rows"]]
    return "\n".join([_stamp(doc["meta"]), "",
                      _table(("scenario", "Newton system", "relative gap", "condition",
                              "CG iterations, Jacobi", "CG iterations, block-Jacobi by leader",
                               "CG iterations, low rank + block-Jacobi", "r"),
                             rows)])


def ball_stage(_arg=None):
    doc = bench("ball_stage")
    rows = [(r["size"], r["method"].replace("_", " "), fmt(r["seconds"], ".3g"),
             fmt(r["ratio_to_ball"], ".3g"), "yes" if r["proven"] else "no")
            for r in doc["rows"]]
    return "\n".join([_stamp(doc["meta"]), "",
                      _table(("order", "method", "seconds (median)", "ratio to the ball stage",
                              "proven"), rows)])


def structured_products(_arg=None):
    doc = bench("structured_products")
    rows = [(f"{r['rows']} × {r['rows']}", r["order"], r["operation"], r["method"],
             fmt(r["seconds"], ".3g"), fmt(r["ratio_to_dense"], ".3g"),
             "yes" if r["agree"] else "no")
            for r in doc["rows"]]
    return "\n".join([_stamp(doc["meta"]), "",
                      _table(("grid", "m(n+m)", "step", "method", "seconds (median)",
                              "ratio to dense", "agree"), rows)])


def threshold_readings(_arg=None):
    """One unstable reading of W^(chi): the Cayley transform's Ritz values against the dense
    eigenvalue problem."""
    doc = bench("threshold_readings")
    rows = [(f"{r['rows']} × {r['rows']}", r["order"], fmt(r["chi"], ".0e"),
             r["method"], fmt(r["seconds"], ".3g"), fmt(r["ratio_to_dense"], ".3g"),
             fmt(r["eigenvalue_real"], ".4g"),
             "–" if r["method"] == "dense" else fmt(r["residual"], ".1e"),
             "yes" if r["decides_unstable"] else "no")
            for r in doc["rows"] if "condition" not in r]
    conditions = [(f"{r['rows']} × {r['rows']}", r["order"],
                   r["method"].removeprefix("condition: "), fmt(r["seconds"], ".3g"),
                   fmt(r["ratio_to_dense"], ".3g"), fmt(r["condition"], ".6g"))
                  for r in doc["rows"] if "condition" in r]
    parts = [_stamp(doc["meta"]), "",
             _table(("grid", "m(n+m)", "χ", "method", "seconds (median)", "ratio to dense",
                     "Re λ found", "residual", "decides unstable"), rows)]
    if conditions:
        parts += ["", "The condition of the Ritz value found, both ways:", "",
                  _table(("grid", "m(n+m)", "method", "seconds (median)",
                          "ratio to inverse iteration", "condition κ"), conditions)]
    return "\n".join(parts)


def run_times(_arg=None):
    doc = bench("run_times")
    cli = [r for r in doc["rows"] if r.get("mode") == "cli"]
    rows = [r for r in doc["rows"] if r.get("mode") != "cli"]
    secs = [k for k in ("core", "observer", "chi", "finite_horizon")
            if any(k in r["seconds"] for r in rows)]
    serial = {r["scenario"]: r["total"] for r in rows if r.get("mode", "serial") == "serial"}
    table = [(r["scenario"], r.get("mode", "serial"),
              *[fmt(r["seconds"].get(k, 0.0), ".1f") for k in secs], fmt(r["total"], ".1f"),
              fmt(r["total"] / serial[r["scenario"]], ".2f") if r["scenario"] in serial else "–",
              fmt(r.get("riccati"), ".2g"), fmt(r.get("simulation"), ".2g"),
              fmt(r.get("cross_check"), ".2g"))
             for r in rows]
    return "\n".join([_stamp(doc["meta"]), "", _table(("scenario", "mode", *secs, "wall",
                                                        "wall / serial", "P⁻ s",
                                                        "modal simulation s",
                                                        "its cross-check s"), table), "",
                      "In the `dask` rows the finite-horizon seconds are the sum of its "
                      "horizons' tasks, wherever each ran, spent while the observer and chi "
                      "sections ran; the chi seconds include the rungs the worker ran for it."]
                     + [f"\nThe main job, `patternbench run {r['scenario']}` with its report in "
                        f"a fresh process: median {fmt(r['total'], '.1f')} s of "
                        f"{len(r['walls'])} runs "
                        f"({', '.join(fmt(w, '.1f') for w in r['walls'])} s)." for r in cli])


def thread_load(arg=None):
    """The table of one ``benchmarks.thread_load`` file (``arg``: the part of its name after
    ``thread_load_``, or none)."""
    doc = bench("thread_load" + (f"_{arg}" if arg else ""))
    rows = [(r["scenario"], "--serial" if r["serial"] else "default", r["busy"],
             fmt(r["median"], ".1f") if r["median"] is not None
             else f"> {fmt(r['timed_out_after'], '.0f')} (ended)", len(r["walls"]) or 1,
             fmt(r["certified"]), fmt(r["chain_fixed_T_ratio"], ".4g"),
             {True: "yes", False: "NO", None: "n/a"}[r["claims_as_committed"]])
            for r in doc["rows"]]
    return _stamp(doc["meta"]) + "\n\n" + _table(
        ("scenario", "threads", "busy processes", "median wall s", "runs",
         "certified rungs", "chain_fixed_T / threshold", "claims as in docs/data/runs"), rows)


def study_scaling(_arg=None):
    doc = bench("study_scaling")
    rows = [(r["workers"], fmt(r["wall"], ".1f"), fmt(r["warm_up"], ".1f"),
             fmt(r["sum_of_points"], ".1f"), fmt(r["efficiency"], ".2f"),
             fmt(r["efficiency_after_warm_up"], ".2f")) for r in doc["rows"]]
    out = [_stamp(doc["meta"]), "", _table(("workers", "wall seconds", "worker warm-up s",
                                            "sum of the points' seconds",
                                            "parallel efficiency", "after the warm-up"), rows)]
    if len(doc["rows"]) > 1:
        a, b = doc["rows"][0], doc["rows"][-1]
        out += ["", f"Speed-up from {a['workers']} to {b['workers']} workers: "
                    f"{fmt(a['wall'] / b['wall'], '.2f')} (the walls include the cluster's start)."]
    return "\n".join(out)


def riccati_scaling(layout):
    doc = bench(f"riccati_scaling_{layout}")
    rows = [(f"{r['N']} ({r['grid']})", fmt(r["ratio"], ".3g"), fmt(r["seconds"], ".3g"),
             fmt(r["relative_residual"], ".1e"), r["method"],
             "fails" if r["scipy_failed"] else fmt(r["relative_residual_scipy"], ".1e"),
             fmt(r["norm_P"], ".1e")) for r in doc["rows"]]
    return _stamp(doc["meta"]) + "\n\n" + _table(
        ("N (grid)", "P⁻ time / scipy time", "P⁻ seconds", "rel. residual P⁻", "method",
         "rel. residual scipy", "‖P⁻‖"), rows)


RENDER = {f.__name__: f for f in (paper_headline, finite_horizon_paper, ladder, grids_distributed,
                                  r_sweep,
                                  grid_finite_horizon, run_summary, grids_ladder_summary,
                                  lmi_solvers, run_times, study_scaling, riccati_scaling,
                                  proofs, verification, stripes_sizes, section_memory,
                                  consensus_rung, codesign_gain, distributed_simulation,
                                  split_chains, thread_load, newton_cg, ball_stage,
                                  threshold_readings, structured_products)}


def render_text(text, where=""):
    """``text`` with every generated block and value rendered from the data."""
    def block(m):
        name, arg = m.group("name"), m.group("arg")
        if name not in RENDER:
            raise DataError(f"{where}: unknown generated block {name!r}")
        head = f"<!-- generated: {name}{' ' + arg if arg else ''} -->\n"
        return head + RENDER[name](arg).rstrip("\n") + "\n" + f"<!-- end: {name} -->"

    def value(m):
        src, path = m.group("run"), m.group("path")
        if src.startswith("code:"):
            v = code_default(src[len("code:"):], path)
        else:
            data = bench(src[len("bench:"):]) if src.startswith("bench:") else run(src)
            v = lookup(data, path)
        return (f"<!-- v {m.group('run')} {m.group('path')} {m.group('fmt')} -->"
                f"{fmt(v, m.group('fmt'))}<!-- /v -->")
    return _VALUE.sub(value, _BLOCK.sub(block, text))


def differing(paths=DOCS):
    """(path, rendered text) of every doc whose text differs from what its data give."""
    out = []
    for p in paths:
        text = p.read_text()
        new = render_text(text, p.name)
        if new != text:
            out.append((p, new))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--check", action="store_true", help="exit 1 when a doc differs, write nothing")
    args = ap.parse_args(argv)
    try:
        diffs = differing()
    except DataError as exc:
        print(f"render_docs: {exc.args[0]}", file=sys.stderr)
        return 2
    if args.check:
        for p, _ in diffs:
            print(f"{p.relative_to(ROOT)} differs from what its data give; "
                  "run python -m benchmarks.render_docs", file=sys.stderr)
        return 1 if diffs else 0
    for p, new in diffs:
        p.write_text(new)
        print(f"rewrote {p.relative_to(ROOT)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
