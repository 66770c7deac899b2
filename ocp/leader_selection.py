"""Leader selection: which leaders, added to the required ones, make the problem cheapest.

Every candidate set holds the required leaders of Assumption 2 (the nodes where
((-L + a I) alpha)_i != 0) plus k extra followers, and must satisfy Assumption 3's
controllability and Assumption 5 (a connected leader graph); observability does not
depend on the leaders. Objectives (all minimised):

* ``trace``: 1/2 tr(P^-_xx), the average optimal cost J_inf over x(0) ~ N(0, I), z(0) = 0;
* ``gain``: chi* lambda_max(T^{-1}), the exact stability threshold of W^(chi) for the
  paper's observer design (11) times its largest inverse eigenvalue, the effective coupling
  gain the observer needs;
* ``norm_P``: ||P^-||_2.

The search is exhaustive where the number of candidate sets is small, else greedy forward
selection followed by a 1-swap local search; the evaluator is a callable on a list of
sets, so the evaluations can run anywhere (the CLI maps them on Dask).
"""

import itertools
import math

import numpy as np

from .assumptions import check_assumptions
from .model import PatternProblem
from .pattern import required_leaders

__all__ = ["OBJECTIVES", "candidate_ok", "leader_objective", "search_leaders"]

OBJECTIVES = ("trace", "gain", "norm_P")


def candidate_ok(problem, leaders):
    """(ok, reason): Assumptions 2, 3 (controllability) and 5 for this leader set."""
    pr = PatternProblem(problem.graph, problem.alpha, list(leaders), problem.a, problem.r)
    diag = check_assumptions(pr)
    for k in ("pattern_equilibrium", "controllable", "leader_graph_connected"):
        if not diag[k].holds:
            return False, diag[k].label
    return True, ""


def leader_objective(problem, leaders, objective):
    """The objective of ``leaders`` (0-based), or (None, reason) when it cannot be computed.

    Returns (value, reason).
    """
    from .observer import design_observer, effective_gain, stability_threshold
    from .riccati import minimal_psd_riccati
    pr = PatternProblem(problem.graph, problem.alpha, list(leaders), problem.a, problem.r)
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    if not ric.success:
        return None, f"P- not accurate: {ric.message}"
    if objective == "trace":
        return 0.5 * float(np.trace(ric.P[:pr.n, :pr.n])), ""
    if objective == "norm_P":
        return float(np.linalg.norm(ric.P, 2)), ""
    des = design_observer(pr, ric.P)
    thr = stability_threshold(pr, des)
    if thr["threshold"] is None:
        return None, thr.get("reason", "no threshold")
    return effective_gain(thr["threshold"], [des.T]), ""


def _better(a, b):
    return b is None or (a is not None and a < b)


def search_leaders(problem, extra_max, evaluate, exhaustive_limit=2000, max_swaps=50):
    """Best leader set for each k = 0..extra_max extra followers.

    ``evaluate(list of leader tuples) -> list of values (None: not computable)``; every set
    passed is valid (Assumptions 2, 3-controllability and 5). Returns (required, entries),
    one entry per k: {"extra", "leaders" (0-based, sorted) or None, "value", "method",
    "evaluated"} or, when no set is valid, {"extra", "leaders": None, "reason"}.
    """
    req = required_leaders(problem.graph, problem.alpha, problem.a)
    followers = [i for i in range(problem.n) if i not in req]
    entries, prev_best = [], None
    for k in range(extra_max + 1):
        if k > len(followers):
            entries.append({"extra": k, "leaders": None,
                            "reason": f"only {len(followers)} followers to add"})
            continue
        if not req and k == 0:
            entries.append({"extra": 0, "leaders": None,
                            "reason": "no node is required (every node can follow) and a leader "
                                      "set cannot be empty"})
            continue
        n_sets = math.comb(len(followers), k)
        if n_sets <= exhaustive_limit:
            sets = [tuple(sorted(req + list(c))) for c in itertools.combinations(followers, k)]
            valid = [s for s in sets if candidate_ok(problem, s)[0]]
            entry = _best_of(valid, evaluate, "exhaustive", k)
        else:
            entry = _greedy_swap(problem, req, followers, k, prev_best, evaluate, max_swaps)
        entries.append(entry)
        prev_best = entry.get("leaders")
    return req, entries


def _best_of(valid, evaluate, method, k):
    if not valid:
        return {"extra": k, "leaders": None, "reason": (
            f"no set with {k} extra leader(s) satisfies Assumptions 2, 3 (controllability) and 5")}
    values = evaluate(valid)
    best, val = None, None
    for s, v in zip(valid, values):
        if _better(v, val):
            best, val = s, v
    if best is None:
        return {"extra": k, "leaders": None, "reason": "no valid set has a computable value",
                "evaluated": len(valid)}
    return {"extra": k, "leaders": list(best), "value": val, "method": method,
            "evaluated": len(valid)}


def _greedy_swap(problem, req, followers, k, prev, evaluate, max_swaps):
    """Greedy forward selection from the best set with k - 1 extras, then 1-swap search."""
    evaluated = 0
    base = tuple(prev) if prev is not None else tuple(req)
    extras = [i for i in base if i not in req]
    while len(extras) < k:
        cands = [tuple(sorted(req + extras + [f])) for f in followers if f not in extras]
        # with too few extras the leader graph may be disconnected whatever is added: then
        # any set is allowed while growing and only the final one must be valid
        valid = [s for s in cands if candidate_ok(problem, s)[0]] or cands
        vals = evaluate(valid)
        evaluated += len(valid)
        best = min(((v, s) for s, v in zip(valid, vals) if v is not None), default=(None, None))
        if best[1] is None:
            best = (None, valid[0])
        extras = [i for i in best[1] if i not in req]
    cur = tuple(sorted(req + extras))
    if not candidate_ok(problem, cur)[0]:
        return {"extra": k, "leaders": None, "evaluated": evaluated, "reason": (
            f"greedy forward selection found no valid set with {k} extra leader(s) (the "
            "exhaustive search was over the limit)")}
    cur_val = evaluate([cur])[0]
    evaluated += 1
    for _ in range(max_swaps):
        swaps = [tuple(sorted(req + [e for e in extras if e != out] + [inn]))
                 for out in extras for inn in followers if inn not in extras]
        valid = [s for s in swaps if candidate_ok(problem, s)[0]]
        if not valid:
            break
        vals = evaluate(valid)
        evaluated += len(valid)
        v, s = min(((v, s) for s, v in zip(valid, vals) if v is not None), default=(None, None))
        if s is None or not _better(v, cur_val):
            break
        cur, cur_val = s, v
        extras = [i for i in cur if i not in req]
    return {"extra": k, "leaders": list(cur), "value": cur_val,
            "method": "greedy + 1-swap (a local optimum, not proven optimal)",
            "evaluated": evaluated}
