"""``patternbench leaders``: leader selection on Dask, each optimum verified by a full run."""

import dataclasses
import sys

import numpy as np

from ocp.errors import InputError
from ocp.leader_selection import OBJECTIVES, leader_objective, search_leaders
from ocp.model import PatternProblem
from ocp.observer import effective_gain

from .results import write_json_atomic

__all__ = ["select_leaders", "run_value"]


def _evaluate_one(problem, leaders, objective):
    """(value, reason); an evaluation that raises is a None with the exception as its reason,
    which the search counts as a failure (an exhaustive search with one is not proven)."""
    from threadpoolctl import threadpool_limits
    try:
        with threadpool_limits(limits=1):
            return leader_objective(problem, leaders, objective)
    except Exception as exc:   # noqa: BLE001 - recorded in leaders.json's failures
        return None, f"{type(exc).__name__}: {exc}"


def run_value(sc, leaders, objective):
    """The objective of ``leaders`` (0-based) recomputed through the full ``run`` path."""
    from .runner import run_scenario
    pr = sc.problem
    N, m = pr.n + len(leaders), len(leaders)
    rng = np.random.default_rng(0)     # the objectives do not depend on the initial states
    sc2 = dataclasses.replace(sc, problem=PatternProblem(pr.graph, pr.alpha, list(leaders), pr.a,
                                                         pr.r),
                              xbar0=rng.uniform(-1, 1, N),
                              observer=dataclasses.replace(sc.observer, chi="threshold",
                                                           xhat0=rng.uniform(-1, 1, (m, N))))
    run = run_scenario(sc2, sections=("core", "observer") if objective == "gain" else ("core",))
    if objective == "trace":
        P = run.core.solution.P
        return 0.5 * float(np.trace(P[:pr.n, :pr.n]))
    if objective == "norm_P":
        return run.core.riccati.norm_P
    ob = run.observer
    if ob is None or ob.design is None or not ob.observer.exact_threshold:
        return None
    return effective_gain(ob.observer.exact_threshold, [ob.design.T])


def select_leaders(sc, extra, objective, out, scheduler=None, workers=None,
                   exhaustive_limit=2000, quiet=False, security=None, node_limit=20000):
    """Best leaders for k = 0..extra extra followers; writes DIR/leaders.json and report.html."""
    from .cluster import dask_client, warm_up
    if objective not in OBJECTIVES:
        raise InputError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    client, cluster = dask_client(scheduler, workers, security)
    calls = [0]
    try:
        warm = warm_up(client)
        problem = client.scatter(sc.problem, broadcast=True)

        def evaluate(sets):
            calls[0] += len(sets)
            if not quiet:
                print(f"  .. evaluating {len(sets)} leader set(s) ({calls[0]} so far)",
                      file=sys.stderr, flush=True)
            futs = client.map(_evaluate_one, [problem] * len(sets), sets,
                              [objective] * len(sets), pure=False)
            return client.gather(futs)

        req, entries, failures = search_leaders(sc.problem, extra, evaluate, objective,
                                                exhaustive_limit, node_limit=node_limit)
    finally:
        client.close()
        if cluster is not None:
            cluster.close()
    best = []
    for e in entries:
        e = dict(e)
        if e.get("leaders") is not None:
            v = run_value(sc, e["leaders"], objective)
            e["verified_value"] = v
            e["verified"] = bool(v is not None and abs(v - e["value"]) <= 1e-9 * max(abs(v), 1e-300))
            e["leaders"] = [i + 1 for i in e["leaders"]]
        best.append(e)
    own = sorted(sc.problem.leaders)
    result = {"scenario": sc.name, "objective": objective, "required": [i + 1 for i in req],
              "best": best, "failures": [{**f, "leaders": [i + 1 for i in f["leaders"]]}
                                         for f in failures],
              "worker_warm_up_seconds": warm,
              "scenario_leaders": {"leaders": [i + 1 for i in own],
                                   "value": _evaluate_one(sc.problem, tuple(own), objective)[0]}}
    out.mkdir(parents=True, exist_ok=True)
    write_json_atomic(out / "leaders.json", result)
    return result
