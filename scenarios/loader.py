"""Scenario files (TOML): schema, validation and the typed Scenario object.

Every error names the file and the key and says what was expected, in one
line (:class:`ScenarioError`); nothing is computed from a file that fails.
"""

import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path

import numpy as np

from lmi.ladder import LadderSettings as LmiSettings
from lmi.interior.solvers import CODESIGN_SOLVERS, SCALAR_LMI_SOLVERS
from ocp import InputError, PatternProblem, checkerboard, stripes
from ocp.errors import LocatedError
from ocp.graphs import cycle_graph, edge_graph, grid_graph, path_graph
from ocp.optimality import HorizonSpec

__all__ = ["ScenarioError", "Scenario", "ObserverSpec", "HorizonSpec", "LmiSettings",
           "ReferenceValues", "load_scenario",
           "bundled_scenarios", "resolve_scenario", "parse_scenario"]

SCHEMA = {
    "": {"name", "description", "graph", "pattern", "system", "initial", "observer",
         "horizons", "lmi", "reference"},
    "graph": {"kind", "rows", "cols", "n", "edges"},
    "pattern": {"alpha", "kind", "orientation", "p0"},
    "system": {"a", "r", "leaders"},
    "initial": {"x0", "z0", "seed", "low", "high"},
    "observer": {"chi", "xhat0", "seed", "low", "high", "t_final"},
    "horizons": {"Tf", "intervals_per_unit", "solver", "solvers", "degree", "collocation",
                 "refine", "collocation_max_intervals", "casadi_setup_limit",
                 "kkt_qr_limit", "refine_max_intervals"},
    "lmi": {"enabled", "codesign", "max_size", "codesign_solver", "codesign_gflop",
            "codesign_seconds", "lmi_solver", "chain", "chain_max_size", "chain_links",
            "chain_seconds", "split_chain_seconds", "split_chain_links"},
    "reference": {"chi", "p_centralized", "p_distributed", "lambda2"},
}
REQUIRED = {"": {"name", "graph", "pattern", "system", "initial"},
            "graph": {"kind"}, "system": {"a", "leaders"}}


class ScenarioError(LocatedError, InputError):
    """A scenario file or a command-line value is malformed; the message names the file
    and the key."""


@dataclass(frozen=True)
class ObserverSpec:
    """[observer] table: coupling gain and observer initial states (Section 4)."""

    chi: object = "paper"          # "paper" (bound 16), "threshold", or a positive number
    xhat0: np.ndarray = None       # (m, n+m) explicit, else drawn from seed
    seed: int = 0
    low: float = -5.0
    high: float = 5.0
    t_final: float = None


@dataclass(frozen=True)
class ReferenceValues:
    """[reference] table: values the paper prints, compared in the claims table (None: not given)."""

    chi: float = None
    p_centralized: float = None
    p_distributed: float = None
    lambda2: float = None


@dataclass(frozen=True)
class Scenario:
    """A loaded scenario: the problem, its initial state and the run options."""

    name: str
    path: str
    description: str
    problem: PatternProblem
    xbar0: np.ndarray
    p0: float
    observer: ObserverSpec
    horizons: HorizonSpec
    lmi: LmiSettings = field(default_factory=LmiSettings)
    reference: ReferenceValues = field(default_factory=ReferenceValues)
    raw: dict = field(default_factory=dict, repr=False)


def bundled_scenarios():
    """Names -> paths of the scenario files shipped in the package."""
    root = resources.files("scenarios") / "files"
    return {p.name[:-5]: Path(str(p)) for p in sorted(root.iterdir(), key=lambda q: q.name)
            if p.name.endswith(".toml")}


def resolve_scenario(spec):
    """A path to a TOML file, or the name of a bundled scenario."""
    p = Path(spec)
    if p.suffix == ".toml" or p.exists():
        return p
    bundled = bundled_scenarios()
    if spec in bundled:
        return bundled[spec]
    raise ScenarioError(spec, "scenario", "no such file and no bundled scenario of that name "
                        f"(bundled: {', '.join(bundled)})")


class _Reader:
    def __init__(self, path):
        self.path = path

    def fail(self, key, expected):
        raise ScenarioError(self.path, key, expected)

    def table(self, data, name):
        t = data.get(name, {})
        if not isinstance(t, dict):
            self.fail(f"[{name}]", "expected a table")
        unknown = set(t) - SCHEMA[name]
        if unknown:
            self.fail(f"[{name}] {sorted(unknown)[0]}",
                      f"unknown key; allowed keys are {', '.join(sorted(SCHEMA[name]))}")
        for k in REQUIRED.get(name, ()):
            if k not in t:
                self.fail(f"[{name}] {k}", "missing required key")
        return t

    def number(self, t, table, key, default=None, positive=False, nonneg=False,
               optional=False):
        if key not in t:
            if default is None and not optional:
                self.fail(f"[{table}] {key}", "missing required key")
            return default
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
            self.fail(f"[{table}] {key}", f"expected a finite number, got {v!r}")
        if positive and v <= 0:
            self.fail(f"[{table}] {key}", f"expected a positive number, got {v!r}")
        if nonneg and v < 0:
            self.fail(f"[{table}] {key}", f"expected a non-negative number, got {v!r}")
        return float(v)

    def integer(self, t, table, key, default=None, minimum=None):
        if key not in t:
            if default is None:
                self.fail(f"[{table}] {key}", "missing required key")
            return default
        v = t[key]
        if isinstance(v, bool) or not isinstance(v, int):
            self.fail(f"[{table}] {key}", f"expected an integer, got {v!r}")
        if minimum is not None and v < minimum:
            self.fail(f"[{table}] {key}", f"expected an integer >= {minimum}, got {v}")
        return v

    def vector(self, t, table, key, length=None):
        v = t[key]
        if not isinstance(v, list) or not all(
                isinstance(e, (int, float)) and not isinstance(e, bool) for e in v):
            self.fail(f"[{table}] {key}", "expected a list of numbers")
        arr = np.asarray(v, dtype=float)
        if not np.all(np.isfinite(arr)):
            self.fail(f"[{table}] {key}", "expected finite numbers")
        if length is not None and arr.size != length:
            self.fail(f"[{table}] {key}", f"expected {length} entries, got {arr.size}")
        return arr


def _graph(rd, g):
    kind = g["kind"]
    allowed = {"grid": {"rows", "cols"}, "path": {"n"}, "cycle": {"n"}, "edges": {"n", "edges"}}
    if kind not in allowed:
        rd.fail("[graph] kind", f"expected one of grid, path, cycle, edges, got {kind!r}")
    extra = set(g) - allowed[kind] - {"kind"}
    if extra:
        rd.fail(f"[graph] {sorted(extra)[0]}", f"not a key of kind = {kind!r} "
                f"(expected {', '.join(sorted(allowed[kind]))})")
    try:
        if kind == "grid":
            return grid_graph(rd.integer(g, "graph", "rows", minimum=1),
                              rd.integer(g, "graph", "cols", minimum=1))
        if kind == "path":
            return path_graph(rd.integer(g, "graph", "n", minimum=1))
        if kind == "cycle":
            return cycle_graph(rd.integer(g, "graph", "n", minimum=3))
        n = rd.integer(g, "graph", "n", minimum=1)
        edges = g.get("edges")
        if (not isinstance(edges, list) or not all(
                isinstance(e, list) and len(e) == 2 and all(
                    isinstance(k, int) and not isinstance(k, bool) for k in e) for e in edges)):
            rd.fail("[graph] edges", "expected a list of [i, j] pairs of 1-based node numbers")
        return edge_graph(n, [(i - 1, j - 1) for i, j in edges])
    except InputError as exc:
        if isinstance(exc, ScenarioError):
            raise
        rd.fail(f"[graph] {kind}", f"cannot build the graph: {exc}")


def _alpha(rd, p, graph):
    if "alpha" in p and "kind" in p:
        rd.fail("[pattern]", "give either alpha or kind, not both")
    if "alpha" in p:
        a = rd.vector(p, "pattern", "alpha", graph.n)
        if not np.all(np.abs(a) == 1.0):
            bad = [i + 1 for i in np.flatnonzero(np.abs(a) != 1.0)]
            rd.fail("[pattern] alpha", f"expected entries +1 or -1; entries {bad[:6]} are not")
        return a
    kind = p.get("kind")
    if kind is None:
        rd.fail("[pattern]", "expected alpha = [...] or kind = \"stripes\" | \"checkerboard\"")
    if graph.kind != "grid":
        rd.fail("[pattern] kind", f"named patterns need a grid graph, got kind = {graph.kind!r}")
    rows, cols = graph.shape
    if kind == "stripes":
        o = p.get("orientation", "vertical")
        if o not in ("vertical", "horizontal"):
            rd.fail("[pattern] orientation", f"expected 'vertical' or 'horizontal', got {o!r}")
        return stripes(rows, cols, o)
    if kind == "checkerboard":
        if "orientation" in p:
            rd.fail("[pattern] orientation", "not a key of kind = 'checkerboard'")
        return checkerboard(rows, cols)
    rd.fail("[pattern] kind", f"expected 'stripes' or 'checkerboard', got {kind!r}")


def _uniform(rd, t, table, size, shape=None):
    seed = rd.integer(t, table, "seed", default=0, minimum=0)
    low = rd.number(t, table, "low", default=-5.0)
    high = rd.number(t, table, "high", default=5.0)
    if not low < high:
        rd.fail(f"[{table}] low", f"expected low < high, got {low} >= {high}")
    rng = np.random.default_rng(seed)
    v = rng.uniform(low, high, size)
    return v if shape is None else v.reshape(shape), seed, low, high


def _parse_header(rd, data):
    unknown = set(data) - SCHEMA[""]
    if unknown:
        rd.fail(sorted(unknown)[0], f"unknown top-level key; allowed: {', '.join(sorted(SCHEMA['']))}")
    for k in REQUIRED[""]:
        if k not in data:
            rd.fail(k, "missing required key" if k == "name" else "missing required table")
    name = data["name"]
    if not isinstance(name, str) or not name:
        rd.fail("name", "expected a non-empty string")
    desc = data.get("description", "")
    if not isinstance(desc, str):
        rd.fail("description", "expected a string")
    return name, desc


def _named_leaders(rd, name, graph, alpha, a):
    """1-based leaders from a keyword: "required", "boundary" or "all"."""
    from ocp.graphs import boundary_nodes, connecting_nodes
    from ocp.pattern import required_leaders
    try:
        if name == "all":
            return list(range(1, graph.n + 1))
        if name == "boundary":
            return [i + 1 for i in boundary_nodes(graph)]
        req = required_leaders(graph, alpha, a)
        if not req:
            req = [0]    # every node can follow: one leader still drives the integrator
        return [i + 1 for i in req + connecting_nodes(graph, req)]
    except InputError as exc:
        rd.fail("[system] leaders", f"cannot choose the {name!r} leaders: {exc}")


def _parse_system(rd, st, graph, alpha):
    a = rd.number(st, "system", "a")
    r = rd.number(st, "system", "r", default=1.0, positive=True)
    leaders = st["leaders"]
    if isinstance(leaders, str):
        if leaders not in ("required", "boundary", "all"):
            rd.fail("[system] leaders", "expected a list of 1-based node numbers or one of "
                    f"\"required\", \"boundary\", \"all\", got {leaders!r}")
        leaders = _named_leaders(rd, leaders, graph, alpha, a)
    if not isinstance(leaders, list) or not leaders or not all(
            isinstance(i, int) and not isinstance(i, bool) for i in leaders):
        rd.fail("[system] leaders", "expected a non-empty list of 1-based node numbers")
    out = [i for i in leaders if not 1 <= i <= graph.n]
    if out:
        rd.fail("[system] leaders", f"expected node numbers in 1..{graph.n}, got {out[0]}")
    if len(set(leaders)) != len(leaders):
        dup = next(i for i in leaders if leaders.count(i) > 1)
        rd.fail("[system] leaders", f"expected distinct nodes, {dup} is repeated")
    return PatternProblem(graph, alpha, [i - 1 for i in leaders], a, r)


def _parse_initial(rd, it, n, m):
    explicit = {"x0", "z0"} & set(it)
    random = {"seed", "low", "high"} & set(it)
    if explicit and random:
        rd.fail("[initial]", "give x0 and z0, or seed (+ low, high), not both")
    if explicit:
        for k in ("x0", "z0"):
            if k not in it:
                rd.fail(f"[initial] {k}", "missing (x0 and z0 go together)")
        return np.concatenate([rd.vector(it, "initial", "x0", n), rd.vector(it, "initial", "z0", m)])
    return _uniform(rd, it, "initial", n + m)[0]


def _parse_observer(rd, ot, n, m):
    chi = ot.get("chi", "paper")
    if isinstance(chi, str):
        if chi not in ("paper", "threshold"):
            rd.fail("[observer] chi", f"expected \"paper\", \"threshold\" or a positive number, got {chi!r}")
    else:
        chi = rd.number(ot, "observer", "chi", positive=True)
    t_final = (rd.number(ot, "observer", "t_final", positive=True) if "t_final" in ot else None)
    if "xhat0" in ot:
        if {"seed", "low", "high"} & set(ot):
            rd.fail("[observer]", "give xhat0, or seed (+ low, high), not both")
        xh = ot["xhat0"]
        if not (isinstance(xh, list) and len(xh) == m and all(isinstance(row, list) for row in xh)):
            rd.fail("[observer] xhat0", f"expected {m} lists (one per leader) of {n + m} numbers")
        rows = [rd.vector({"xhat0": row}, "observer", "xhat0", n + m) for row in xh]
        return ObserverSpec(chi, np.vstack(rows), t_final=t_final)
    xh, seed, low, high = _uniform(rd, ot, "observer", m * (n + m), (m, n + m))
    return ObserverSpec(chi, xh, seed, low, high, t_final)


def _parse_horizons(rd, ht):
    hdef = HorizonSpec()
    Tf = hdef.Tf
    if "Tf" in ht:
        Tf = tuple(rd.vector(ht, "horizons", "Tf"))
        if not Tf or min(Tf) <= 0:
            rd.fail("[horizons] Tf", "expected a non-empty list of positive horizons")
    ipu = rd.number(ht, "horizons", "intervals_per_unit", default=hdef.intervals_per_unit,
                    positive=True)
    if "solver" in ht and "solvers" in ht:
        rd.fail("[horizons]", "give solver or solvers, not both")
    solvers = hdef.solvers
    if "solver" in ht:
        solvers = (ht["solver"],)
    if "solvers" in ht:
        solvers = tuple(ht["solvers"]) if isinstance(ht["solvers"], list) else None
    from ocp.transcription import ALL_SOLVERS
    if not solvers or not all(isinstance(s, str) and s in ALL_SOLVERS for s in solvers):
        rd.fail("[horizons] solvers", f"expected a list of solver names from {', '.join(ALL_SOLVERS)}")
    degree = rd.integer(ht, "horizons", "degree", default=hdef.degree, minimum=1)
    coll = ht.get("collocation", hdef.collocation)
    if coll not in ("radau", "legendre"):
        rd.fail("[horizons] collocation", f"expected 'radau' or 'legendre', got {coll!r}")
    refine = hdef.refine
    if "refine" in ht:
        rv = ht["refine"]
        if not (isinstance(rv, list) and rv and all(isinstance(k, int) and not isinstance(k, bool)
                                                    and k >= 1 for k in rv)):
            rd.fail("[horizons] refine", "expected a list of positive integers")
        refine = tuple(rv)
    cmax = rd.integer(ht, "horizons", "collocation_max_intervals",
                      default=hdef.collocation_max_intervals, minimum=2)
    setup = rd.number(ht, "horizons", "casadi_setup_limit", default=hdef.casadi_setup_limit,
                      positive=True)
    kkt = rd.number(ht, "horizons", "kkt_qr_limit", default=hdef.kkt_qr_limit, positive=True)
    rmax = rd.integer(ht, "horizons", "refine_max_intervals",
                      default=hdef.refine_max_intervals, minimum=4)
    return HorizonSpec(Tf, ipu, solvers, degree, coll, refine, cmax, setup, kkt, rmax)


def _parse_lmi(rd, lt):
    d = LmiSettings()
    for k in ("enabled", "codesign", "chain"):
        if k in lt and not isinstance(lt[k], bool):
            rd.fail(f"[lmi] {k}", "expected true or false")
    csolver = lt.get("codesign_solver", d.codesign_solver)
    if csolver not in CODESIGN_SOLVERS:
        rd.fail("[lmi] codesign_solver", "expected one of "
                + ", ".join(f'"{x}"' for x in CODESIGN_SOLVERS) + f", got {csolver!r}")
    lsolver = lt.get("lmi_solver", d.lmi_solver)
    if lsolver not in SCALAR_LMI_SOLVERS:
        rd.fail("[lmi] lmi_solver", "expected one of " + ", ".join(f'"{x}"' for x in SCALAR_LMI_SOLVERS)
                + f", got {lsolver!r}")
    return LmiSettings(
        enabled=lt.get("enabled", d.enabled), codesign=lt.get("codesign", d.codesign),
        max_size=rd.integer(lt, "lmi", "max_size", default=d.max_size, minimum=1),
        codesign_solver=csolver, lmi_solver=lsolver, chain=lt.get("chain", d.chain),
        codesign_gflop=rd.number(lt, "lmi", "codesign_gflop", default=d.codesign_gflop,
                                 positive=True),
        codesign_seconds=rd.number(lt, "lmi", "codesign_seconds", default=d.codesign_seconds,
                                   positive=True, optional=True),
        chain_max_size=rd.integer(lt, "lmi", "chain_max_size", default=d.chain_max_size, minimum=1),
        chain_links=rd.integer(lt, "lmi", "chain_links", default=d.chain_links, minimum=1),
        chain_seconds=rd.number(lt, "lmi", "chain_seconds", default=d.chain_seconds,
                                positive=True, optional=True),
        split_chain_seconds=rd.number(lt, "lmi", "split_chain_seconds",
                                      default=d.split_chain_seconds, positive=True,
                                      optional=True),
        split_chain_links=rd.integer(lt, "lmi", "split_chain_links",
                                     default=d.split_chain_links, minimum=1))


def _parse_reference(rd, ft):
    vals = {}
    for k in SCHEMA["reference"]:
        if k in ft:
            vals[k] = rd.number(ft, "reference", k)
    return ReferenceValues(**vals)


def parse_scenario(data, path="<scenario>"):
    """Build a :class:`Scenario` from an already parsed TOML mapping, one table at a time."""
    rd = _Reader(path)
    name, desc = _parse_header(rd, data)
    graph = _graph(rd, rd.table(data, "graph"))
    pt = rd.table(data, "pattern")
    alpha = _alpha(rd, pt, graph)
    p0 = rd.number(pt, "pattern", "p0", default=1.0, positive=True)
    problem = _parse_system(rd, rd.table(data, "system"), graph, alpha)
    n, m = problem.n, problem.m
    xbar0 = _parse_initial(rd, rd.table(data, "initial"), n, m)
    ospec = _parse_observer(rd, rd.table(data, "observer"), n, m)
    hspec = _parse_horizons(rd, rd.table(data, "horizons"))
    lmi = _parse_lmi(rd, rd.table(data, "lmi"))
    ref = _parse_reference(rd, rd.table(data, "reference"))
    return Scenario(name, str(path), desc, problem, xbar0, p0, ospec, hspec, lmi, ref, data)


def load_scenario(spec):
    """Load a scenario by path or bundled name.

    Parameters
    ----------
    spec : str or path-like
        A path to a TOML file, or the name of a bundled scenario (``patternbench list``).

    Returns
    -------
    Scenario
        The parsed scenario: its :class:`ocp.PatternProblem` as ``problem``, and its tables.

    Raises
    ------
    ScenarioError
        The file does not exist or cannot be read, is not TOML, or breaks the schema
        (docs/scenarios.md). The message names the file, the key and what was expected.

    Examples
    --------
    >>> sc = load_scenario("paper_3x3")
    >>> sc.problem.n, sc.problem.m
    (9, 7)
    """
    path = resolve_scenario(spec)
    try:
        with open(path, "rb") as fh:
            data = tomllib.load(fh)
    except FileNotFoundError:
        raise ScenarioError(path, "file", "does not exist") from None
    except tomllib.TOMLDecodeError as exc:
        raise ScenarioError(path, "TOML", f"malformed: {exc}") from None
    except OSError as exc:
        raise ScenarioError(path, "file", f"cannot be read: {exc.strerror}") from None
    try:
        return parse_scenario(data, path)
    except ScenarioError:
        raise
    except InputError as exc:
        raise ScenarioError(path, "scenario", str(exc)) from None
