"""Studies: a base scenario swept over a grid of values, run point by point on Dask.

A study file names a base scenario, the sections to run, a ``[grid]`` of dotted
scenario keys and optionally a ``[zip]`` of dotted keys whose lists, of one length, vary
together as one more axis (``graph.rows`` and ``graph.cols`` for square grids); every point
of the cartesian product is the base scenario with those values set, validated like any
scenario file and run through :func:`scenarios.runner.run_scenario` as one Dask task. The
client writes each finished point's results.json (atomically) as it arrives, so an
interrupted study keeps every finished point, and the same command on the same folder
resumes it.

The engine is ``dask.distributed``: a :class:`~dask.distributed.LocalCluster` of process
workers (one thread each, BLAS pinned to one thread) by default, or any running cluster by
its scheduler address. A worker that dies mid-task loses nothing: the scheduler runs its
tasks again elsewhere.
"""

import copy
import csv
import hashlib
import io
import itertools
import json
import math
import sys
import tomllib
from dataclasses import dataclass
from pathlib import Path

from ocp import clock

from .cluster import dask_client, warm_up
from .loader import SCHEMA, ScenarioError, parse_scenario, resolve_scenario
from .records import GROWTH_FIELDS, SECTIONS, STUDY_FIELDS, run_to_dict
from .results import to_jsonable, write_json_atomic, write_text_atomic

__all__ = ["Study", "StudyPoint", "load_study", "run_point", "run_study", "STUDY_FIELDS",
           "growth_exponents"]

_STUDY_KEYS = {"name", "base", "sections", "grid", "zip", "description"}


@dataclass(frozen=True)
class StudyPoint:
    """One point: its name, the grid values set (by dotted key) and the scenario data."""

    name: str
    values: dict
    data: dict


@dataclass(frozen=True)
class Study:
    """A parsed study file."""

    name: str
    path: str
    base: str
    sections: tuple
    grid: dict            # dotted key -> list of values: [grid]'s, then [zip]'s, in order
    points: tuple
    fingerprint: str      # hash of the study file and the base scenario file
    zipped: tuple = ()    # the keys of [zip], which vary together as one axis


def _fail(path, key, expected):
    raise ScenarioError(path, key, expected)


def _set_dotted(data, key, value, path, table="grid"):
    parts = key.split(".")
    node = data
    for p in parts[:-1]:
        nxt = node.setdefault(p, {})
        if not isinstance(nxt, dict):
            _fail(path, f"[{table}] {key}", f"{p!r} is not a table of the base scenario")
        node = nxt
    node[parts[-1]] = value


def load_study(spec):
    """Parse and validate a study file. Raises :class:`ScenarioError` (one line)."""
    path = Path(spec)
    try:
        text = path.read_bytes()
        raw = tomllib.loads(text.decode("utf-8"))
    except FileNotFoundError:
        _fail(path, "file", "does not exist")
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as exc:
        _fail(path, "TOML", f"malformed: {exc}")
    unknown = set(raw) - _STUDY_KEYS
    if unknown:
        _fail(path, sorted(unknown)[0], f"unknown key; allowed: {', '.join(sorted(_STUDY_KEYS))}")
    for k in ("name", "base"):
        if k not in raw:
            _fail(path, k, "missing required key")
    if "grid" not in raw and "zip" not in raw:
        _fail(path, "grid", "missing: a study needs a [grid] or a [zip] table of dotted keys")
    name, base = raw["name"], raw["base"]
    if not isinstance(name, str) or not name or any(c in name for c in "/\\"):
        _fail(path, "name", "expected a non-empty string without slashes")
    if not isinstance(base, str) or not base:
        _fail(path, "base", "expected a bundled scenario name or a path relative to the study file")
    local = path.parent / base
    base_path = local if (local.suffix == ".toml" and local.exists()) else resolve_scenario(base)
    try:
        base_bytes = Path(base_path).read_bytes()
        base_raw = tomllib.loads(base_bytes.decode("utf-8"))
    except (OSError, tomllib.TOMLDecodeError) as exc:
        _fail(path, "base", f"cannot read the base scenario {base_path}: {exc}")
    sections = raw.get("sections", ["core", "observer"])
    if (not isinstance(sections, list) or not sections
            or not all(isinstance(s, str) and s in SECTIONS for s in sections)):
        _fail(path, "sections", f"expected a list of section names from {', '.join(SECTIONS)}")
    grid = _axes(path, raw, "grid")
    zipped = _axes(path, raw, "zip")
    lengths = {len(v) for v in zipped.values()}
    if len(lengths) > 1:
        _fail(path, "[zip]", f"expected lists of one length (they vary together), got lengths "
              f"{sorted(lengths)}")
    both = set(grid) & set(zipped)
    if both:
        _fail(path, f"[zip] {sorted(both)[0]}", "already swept in [grid]; sweep a key once")
    axes = [list(v) for v in grid.values()]
    if zipped:
        axes.append([tuple(vs) for vs in zip(*zipped.values())])
    keys = list(grid) + list(zipped)
    points = []
    for idx, combo in enumerate(itertools.product(*axes)):
        flat = list(combo[:len(grid)]) + (list(combo[-1]) if zipped else [])
        data = copy.deepcopy(base_raw)
        values = dict(zip(keys, flat))
        for k, v in values.items():
            _set_dotted(data, k, v, path, "zip" if k in zipped else "grid")
        points.append(StudyPoint(f"p{idx:04d}", values, data))
    fp = hashlib.sha256(text + b"\0" + base_bytes).hexdigest()[:16]
    return Study(name, str(path), str(base_path), tuple(sections), {**grid, **zipped},
                 tuple(points), fp, tuple(zipped))


def _axes(path, raw, table):
    """The ``[grid]`` or ``[zip]`` table: dotted key -> non-empty list ({} if absent)."""
    if table not in raw:
        return {}
    axes = raw[table]
    if not isinstance(axes, dict) or not axes:
        _fail(path, f"[{table}]", "expected a table of dotted scenario keys, each a list of "
              "values")
    for k, v in axes.items():
        if not isinstance(v, list) or not v:
            _fail(path, f"[{table}] {k}", "expected a non-empty list of values")
        if "." not in k:
            _fail(path, f"[{table}] {k}", "expected a dotted key TABLE.KEY of the scenario, "
                  "e.g. \"system.r\"")
        name, _, key = k.partition(".")
        if name not in SCHEMA or not name:
            _fail(path, f"[{table}] {k}", f"{name!r} is not a scenario table; expected one of "
                  + ", ".join(sorted(t for t in SCHEMA if t)))
        if key not in SCHEMA[name]:
            _fail(path, f"[{table}] {k}", f"{key!r} is not a key of [{name}]; expected one of "
                  + ", ".join(sorted(SCHEMA[name])))
    return axes


def _dotted(d, key):
    node = d
    for p in key.split("."):
        if not isinstance(node, dict) or p not in node:
            return None
        node = node[p]
    return node if isinstance(node, (int, float, str, bool)) or node is None else None


def _point_status(res):
    if _failing_assumptions(res):
        return "not_applicable"
    for key in ("riccati", "centralized", "observer", "distributed", "chi", "optimality"):
        sec = res.get(key)
        if isinstance(sec, dict) and sec.get("status") == "failed":
            return "failed"
    return "ok"


def _failing_assumptions(res):
    return [k for k, v in res.get("assumptions", {}).items() if not v.get("holds")]


def _not_applicable_why(res):
    """Which assumptions a not-applicable point fails, with the first one's detail."""
    failing = _failing_assumptions(res)
    first = str(res["assumptions"][failing[0]].get("detail") or "").splitlines()
    detail = f" ({first[0][:200]})" if first else ""
    return f"not applicable: {', '.join(failing)} fails{detail}"


def run_point(study_name, point_name, data, sections):
    """Run one point (the Dask task): validate, run, and return its row and results.

    Never raises for the point's own sake: a bad point or a failing run comes back as
    ``status = "failed"`` with a one-line error. BLAS is pinned to one thread.
    """
    from threadpoolctl import threadpool_limits

    from .runner import run_scenario

    t0 = clock.now()
    try:
        sc = parse_scenario(data, f"{study_name}:{point_name}")
        with threadpool_limits(limits=1):
            run = run_scenario(sc, sections=tuple(sections))
        res = to_jsonable(run_to_dict(run))
        status = _point_status(res)
        why = _not_applicable_why(res) if status == "not_applicable" else ""
        return {"status": status, "error": why, "results": res, "seconds": clock.now() - t0}
    except Exception as exc:   # noqa: BLE001 - a point's failure is data for the study
        line = f"{type(exc).__name__}: {exc}".splitlines()[0][:400]
        return {"status": "failed", "error": line, "results": None,
                "seconds": clock.now() - t0}


def _row(study, point, outcome):
    row = {"point": point.name}
    for k in study.grid:
        row[k] = point.values[k]
    row["status"] = outcome["status"]
    row["error"] = outcome.get("error", "")
    res = outcome.get("results") or {}
    for f in STUDY_FIELDS:
        v = _dotted(res, f)
        row[f] = "" if v is None else v
    row["seconds"] = outcome.get("seconds", "")
    return row


def growth_exponents(rows, fields=GROWTH_FIELDS, x="graph.n"):
    """Per field, the least-squares power law y = c n^b over the points with status "ok" and
    a positive value: {"exponent": b, "prefactor": c, "points": k, "n": [min, max],
    "log_residual": the largest |log y - log(c n^b)|}; a field with fewer than three such
    points at distinct n is left out."""
    out = {}
    for f in fields:
        pts = [(float(r[x]), float(r[f])) for r in rows
               if r.get("status") == "ok" and isinstance(r.get(x), (int, float))
               and isinstance(r.get(f), (int, float)) and not isinstance(r.get(f), bool)
               and r[f] > 0 and math.isfinite(r[f]) and r[x] > 0]
        if len({p[0] for p in pts}) < 3:
            continue
        lx = [math.log(p[0]) for p in pts]
        ly = [math.log(p[1]) for p in pts]
        mx, my = sum(lx) / len(lx), sum(ly) / len(ly)
        b = (sum((a - mx) * (c - my) for a, c in zip(lx, ly))
             / sum((a - mx) ** 2 for a in lx))
        a0 = my - b * mx
        out[f] = {"exponent": b, "prefactor": math.exp(a0), "points": len(pts),
                  "n": [min(p[0] for p in pts), max(p[0] for p in pts)],
                  "log_residual": max(abs(c - a0 - b * a) for a, c in zip(lx, ly))}
    return out


def _csv_text(study, rows):
    buf = io.StringIO()
    cols = ["point", *study.grid, "status", "error", *STUDY_FIELDS, "seconds"]
    w = csv.DictWriter(buf, fieldnames=cols, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow(r)
    return buf.getvalue()


class _Progress:
    def __init__(self, total, quiet):
        self.total, self.quiet, self.t0 = total, quiet, clock.now()
        self.tty = sys.stderr.isatty()
        self.last = 0.0

    def update(self, done, failed, skipped=0):
        if self.quiet:
            return
        now = clock.now()
        if self.tty or now - self.last > 5 or done == self.total:
            ran = done - skipped
            rate = ran / (now - self.t0) if ran else 0.0
            eta = (self.total - done) / rate if rate else math.nan
            bar = "#" * int(30 * done / max(self.total, 1))
            msg = (f"[{bar:<30s}] {done}/{self.total} points, {failed} failed, "
                   f"ETA {eta:.0f} s" if math.isfinite(eta) else
                   f"[{bar:<30s}] {done}/{self.total} points, {failed} failed")
            print(("\r" if self.tty else "") + msg, end="" if self.tty else "\n",
                  file=sys.stderr, flush=True)
            self.last = now

    def close(self):
        if not self.quiet and self.tty:
            print(file=sys.stderr)


def _point_size(study, point):
    """m(n + m), the observer's dimension, of a point (0 if it does not parse): the points
    are started largest first, so that the longest does not start last and hold the study."""
    try:
        pr = parse_scenario(point.data, f"{study.name}:{point.name}").problem
    except Exception:   # noqa: BLE001 - a bad point fails in its task, with its message
        return 0
    return int(pr.m * pr.N)


def _manifest(study):
    return {"study": study.name, "fingerprint": study.fingerprint, "base": study.base,
            "sections": list(study.sections), "grid": study.grid, "zip": list(study.zipped),
            "points": {p.name: p.values for p in study.points}}


def _finished(out, study):
    """Finished points on disk, after checking the folder belongs to this very study."""
    mpath = out / "study.json"
    if not mpath.exists():
        return {}
    try:
        old = json.loads(mpath.read_text())
    except json.JSONDecodeError:
        raise ScenarioError(mpath, "study.json", "not valid JSON: remove the folder or use another --out") from None
    if old.get("fingerprint") != study.fingerprint:
        raise ScenarioError(mpath, "fingerprint", "this folder holds a study of another study file "
                            "or base scenario (it changed); use a new --out to keep results apart")
    done = {}
    for p in study.points:
        f = out / "points" / p.name / "outcome.json"
        if f.exists():
            try:
                done[p.name] = json.loads(f.read_text())
            except json.JSONDecodeError:
                pass
    return done


def _save_point(out, point, outcome):
    folder = out / "points" / point.name
    folder.mkdir(parents=True, exist_ok=True)
    if outcome.get("results") is not None:
        write_json_atomic(folder / "results.json", outcome["results"])
    slim = {k: v for k, v in outcome.items() if k != "results"}
    slim["values"] = point.values
    slim["row"] = outcome.get("row")
    write_json_atomic(folder / "outcome.json", slim)


def _submit_points(client, study, todo):
    """{future: point} of every point of ``todo``, submitted largest first: a task sent to
    an idle worker starts before the next one arrives, so the order of submission, not only
    the priority, decides which points run first."""
    sizes = {p.name: _point_size(study, p) for p in todo}
    return {client.submit(run_point, study.name, p.name, p.data, list(study.sections),
                          key=f"{study.name}-{study.fingerprint}-{p.name}", pure=False,
                          priority=sizes[p.name]): p
            for p in sorted(todo, key=lambda p: -sizes[p.name])}


def run_study(study, out, scheduler=None, workers=None, quiet=False, security=None):
    """Run every point not yet finished in ``out``; returns (rows, skipped, interrupted).

    The cluster is reached before anything is written: a scheduler that cannot be used
    (:class:`scenarios.cluster.ClusterError`, :class:`~scenarios.cluster.ClusterConnectionError`) leaves ``out`` as it was.
    """
    t_start = clock.now()
    out = Path(out)
    done = _finished(out, study)
    rows = {name: o["row"] for name, o in done.items() if o.get("row")}
    todo = [p for p in study.points if p.name not in rows]
    client = cluster = None
    if todo:
        client, cluster = dask_client(scheduler, workers, security)
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "study.json", _manifest(study))
    skipped = len(study.points) - len(todo)
    if skipped and not quiet:
        print(f"resuming: {skipped} finished point(s) skipped", file=sys.stderr)
    prog = _Progress(len(study.points), quiet)
    failed = sum(1 for r in rows.values() if r["status"] == "failed")
    prog.update(len(rows), failed, skipped)
    interrupted = False
    if todo:
        from dask.distributed import as_completed
        try:
            warm = warm_up(client)
            write_json_atomic(out / "study.json", {**_manifest(study),
                                                   "worker_warm_up_seconds": warm})
            if not quiet:
                print(f"{len(warm)} worker(s) warmed up in {max(warm.values()):.1f} s (not "
                      "counted in the points' seconds)", file=sys.stderr)
            futures = _submit_points(client, study, todo)
            try:
                for fut in as_completed(futures):
                    p = futures[fut]
                    try:
                        outcome = fut.result()
                    except Exception as exc:   # noqa: BLE001 - e.g. a task that killed every worker
                        outcome = {"status": "failed", "results": None, "seconds": "",
                                   "error": f"{type(exc).__name__}: {exc}".splitlines()[0][:400]}
                    outcome["row"] = _row(study, p, outcome)
                    _save_point(out, p, outcome)
                    rows[p.name] = outcome["row"]
                    failed += outcome["status"] == "failed"
                    prog.update(len(rows), failed, skipped)
            except KeyboardInterrupt:
                interrupted = True
                for fut in futures:
                    fut.cancel()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()
    prog.close()
    ordered = [rows[p.name] for p in study.points if p.name in rows]
    write_text_atomic(out / "study.csv", _csv_text(study, ordered))
    manifest = json.loads((out / "study.json").read_text())
    write_json_atomic(out / "study.json", {**manifest, "growth": growth_exponents(ordered),
                                           "wall_seconds": clock.now() - t_start,
                                           "points_skipped": skipped})
    return ordered, skipped, interrupted
