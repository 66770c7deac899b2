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

The candidate sets of one k are the leaves of an include/exclude tree over the followers,
pruned where no connected leader graph can be completed (:func:`connected_supersets`).
Where a k has at most ``exhaustive_limit`` connected sets, every one is evaluated. Above
it, ``trace`` is searched by branch and bound: adding a leader never raises the optimal
cost from z(0) = 0 (:func:`_branch_and_bound`), so the value of a node's forced leaders
together with all its still-free nodes bounds every completion below. ``gain`` and
``norm_P`` have no such bound; above the limit they get greedy forward selection and a
1-swap search, labelled as a heuristic. The evaluator is a callable on a list of sets, so
the evaluations can run anywhere (the CLI maps them on Dask).
"""

import heapq
import itertools
import math
from collections import deque

import numpy as np

from .assumptions import check_assumptions
from .errors import InputError
from .model import PatternProblem
from .pattern import required_leaders

__all__ = ["OBJECTIVES", "BOUNDED_OBJECTIVES", "candidate_ok", "connected_supersets",
           "leader_objective", "search_leaders"]

OBJECTIVES = ("trace", "gain", "norm_P")
# objectives whose value on a superset bounds every subset below (_branch_and_bound)
BOUNDED_OBJECTIVES = ("trace",)
# a node is pruned only when its bound exceeds the incumbent by more than this relative
# amount, which exceeds the relative error of two accepted P^- (whose residual test is
# far tighter), so no set better than the incumbent is pruned by rounding
PRUNE_RTOL = 1e-9
# subtrees with at most this many connected sets are evaluated set by set, not bounded
SMALL_SUBTREE = 8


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
    if thr.threshold is None:
        return None, thr.reason or "no threshold"
    return effective_gain(thr.threshold, [des.T]), ""


# --- the connected-set tree ---------------------------------------------------------------

def _adjacency(graph):
    adj = [[] for _ in range(graph.n)]
    for i, j in graph.edges:
        adj[i].append(j)
        adj[j].append(i)
    return adj


def _component(adj, start, allowed):
    seen, todo = set(start), list(start)
    while todo:
        v = todo.pop()
        for w in adj[v]:
            if w in allowed and w not in seen:
                seen.add(w)
                todo.append(w)
    return seen


def _nodes_to_connect(adj, forced, free):
    """A lower bound on the free nodes any connected superset of ``forced`` must add.

    The largest, over pairs of components of the graph induced on ``forced``, of the
    fewest free nodes on a path joining them (a 0-1 BFS: free nodes cost 1, forced 0).
    """
    comps, left = [], set(forced)
    while left:
        c = _component(adj, [min(left)], forced)
        comps.append(c)
        left -= c
    if len(comps) <= 1:
        return 0
    allowed = forced | free
    need = 0
    for c in comps[:-1]:
        dist = {v: 0 for v in c}
        dq = deque(c)
        while dq:
            v = dq.popleft()
            for w in adj[v]:
                if w not in allowed:
                    continue
                d = dist[v] + (w in free)
                if d < dist.get(w, math.inf):
                    dist[w] = d
                    (dq.append if w in free else dq.appendleft)(w)
        for c2 in comps:
            if c2 is not c:
                need = max(need, min(dist.get(v, math.inf) for v in c2))
    return need


def _reduce(adj, forced, free, size):
    """The free nodes a connected set of ``size`` holding ``forced`` may still use, or None.

    Free nodes outside the component of G[forced | free] that holds ``forced`` are dropped;
    None when ``forced`` spans two components, that component is too small, or joining the
    components of G[forced] needs more nodes than are left to add.
    """
    if len(forced) > size or len(forced) + len(free) < size:
        return None
    if not forced:
        return free
    comp = _component(adj, [min(forced)], forced | free)
    if not forced <= comp:
        return None
    free = free & comp
    if len(forced) + len(free) < size:
        return None
    if _nodes_to_connect(adj, forced, free) > size - len(forced):
        return None
    return free


def _branch_node(adj, forced, free):
    """The free node to branch on: the smallest one next to ``forced`` (or the smallest)."""
    nxt = [w for w in free if any(v in forced for v in adj[w])]
    return min(nxt) if nxt else min(free)


def _children(adj, forced, free, size):
    """The include and exclude children of a tree node, reduced; leaves come back as sets."""
    u = _branch_node(adj, forced, free)
    out = []
    for f, g in ((forced | {u}, free - {u}), (forced, free - {u})):
        g = _reduce(adj, f, g, size)
        if g is not None:
            out.append((f, g))
    return out


def _is_leaf(forced, free, size):
    return len(forced) == size or len(forced) + len(free) == size


def _leaf_set(forced, free, size):
    return tuple(sorted(forced if len(forced) == size else forced | free))


def connected_supersets(graph, required, candidates, size, limit=None):
    """The sets of ``size`` nodes that hold ``required`` and induce a connected subgraph.

    The extra nodes come from ``candidates``. The sets are the leaves of an include/exclude
    tree pruned by :func:`_reduce`, so their number, not C(len(candidates), k), sets the
    cost. Returns a list of sorted tuples, or None when there are more than ``limit``.
    """
    adj = _adjacency(graph)
    forced = frozenset(required)
    free = _reduce(adj, forced, frozenset(candidates) - forced, size)
    return [] if free is None else _leaves(adj, forced, free, size, limit)


def _walk(adj, forced, free, size):
    """The connected sets below the tree node (forced, free), depth first, include first."""
    stack = [(forced, free)]
    while stack:
        f, g = stack.pop()
        if _is_leaf(f, g, size):
            s = _leaf_set(f, g, size)
            if len(s) == 1 or _component(adj, [s[0]], set(s)) == set(s):
                yield s
            continue
        stack.extend(reversed(_children(adj, f, g, size)))


def _leaves(adj, forced, free, size, limit=None):
    """The connected sets below the tree node (forced, free), sorted, or None past ``limit``."""
    out = list(itertools.islice(_walk(adj, forced, free, size),
                                None if limit is None else limit + 1))
    return None if limit is not None and len(out) > limit else sorted(out)


# --- the search ---------------------------------------------------------------------------

class _Evaluator:
    """Evaluates sets through the caller's ``evaluate``, once each, and keeps the failures."""

    def __init__(self, evaluate):
        self._evaluate = evaluate
        self.values = {}
        self.failures = []

    def __call__(self, sets):
        new = list(dict.fromkeys(s for s in sets if s not in self.values))
        if new:
            for s, (v, reason) in zip(new, self._evaluate(new)):
                self.values[s] = v
                if v is None:
                    self.failures.append({"leaders": list(s), "reason": reason or "no value"})
        return [self.values[s] for s in sets]


def _better(a, b):
    return b is None or (a is not None and a < b)


def search_leaders(problem, extra_max, evaluate, objective="trace", exhaustive_limit=2000,
                   max_swaps=50, node_limit=20000, batch=16):
    """Best leader set for each k = 0..extra_max extra followers.

    Parameters
    ----------
    problem : PatternProblem
    extra_max : int
    evaluate : callable
        ``evaluate(list of leader tuples) -> list of (value, reason)``, value None where the
        objective could not be computed (reason says why).
    objective : {"trace", "gain", "norm_P"}
        Which objective ``evaluate`` computes: it decides whether branch and bound applies.
    exhaustive_limit : int
        Largest number of connected candidate sets of one k that are all evaluated.
    max_swaps : int
        Cap on the 1-swap moves of the heuristic.
    node_limit, batch : int
        Cap on the branch-and-bound evaluations of one k; tree nodes expanded per round
        (each round is one call of ``evaluate``).

    Returns
    -------
    (required, entries, failures)
        One entry per k: "extra", "leaders" (0-based, sorted) or None with "reason",
        "value", "method" ("exhaustive", "branch-and-bound" or "greedy + 1-swap"),
        "proven_optimal", "evaluated", "failed"; branch and bound adds "lower_bound", the
        heuristic "local_optimum". ``failures`` lists each set whose evaluation failed, by k.
    """
    if objective not in OBJECTIVES:
        raise InputError(f"objective must be one of {OBJECTIVES}, got {objective!r}")
    req = required_leaders(problem.graph, problem.alpha, problem.a)
    followers = [i for i in range(problem.n) if i not in req]
    entries, failures, prev_best = [], [], None
    for k in range(extra_max + 1):
        ev = _Evaluator(evaluate)
        if k > len(followers):
            entry = {"reason": f"only {len(followers)} followers to add"}
        elif not req and k == 0:
            entry = {"reason": "no node is required (every node can follow) and a leader set "
                               "cannot be empty"}
        else:
            entry = _search_k(problem, objective, req, followers, k, prev_best, ev,
                              exhaustive_limit, max_swaps, node_limit, batch)
        entry = {"extra": k, "leaders": None, **entry}
        if entry["leaders"] is None:
            entry.setdefault("proven_optimal", False)
        entry["evaluated"] = len(ev.values)
        entry["failed"] = len(ev.failures)
        failures.extend({"extra": k, **f} for f in ev.failures)
        entries.append(entry)
        prev_best = entry["leaders"]
    return req, entries, failures


def _search_k(problem, objective, req, followers, k, prev, ev, limit, max_swaps, node_limit,
              batch):
    size = len(req) + k
    sets = connected_supersets(problem.graph, req, followers, size, limit)
    if sets is not None:
        valid = [s for s in sets if candidate_ok(problem, s)[0]]
        if not valid:
            return {"method": "exhaustive", "reason": (
                f"no set with {k} extra leader(s) satisfies Assumptions 2, 3 "
                "(controllability) and 5")}
        return _best_of(valid, ev(valid), "exhaustive", proven=True, ev=ev)
    if objective in BOUNDED_OBJECTIVES:
        return _branch_and_bound(problem, req, followers, size, ev, node_limit, batch)
    return _greedy_swap(problem, req, followers, k, prev, ev, max_swaps, limit)


def _best_of(sets, values, method, proven, ev):
    best, val = None, None
    for s, v in zip(sets, values):
        if _better(v, val):
            best, val = s, v
    if best is None:
        return {"method": method, "reason": "no valid set has a computable value"}
    return {"leaders": list(best), "value": val, "method": method,
            "proven_optimal": bool(proven and not ev.failures)}


def _branch_and_bound(problem, req, followers, size, ev, node_limit, batch):
    """Best-first branch and bound over the connected-set tree, for ``trace``.

    For leader sets S subset S', 1/2 tr(P^-_xx(S')) <= 1/2 tr(P^-_xx(S)). The minimal PSD
    solution P^- of (7) is the value of problem (4) over all inputs (Willems 1971), and
    Q_bar = blkdiag(Q, 0) does not depend on the leaders. From (x(0), z_S(0), 0), the
    inputs v_S of S with v_j = 0 for j in S' \\ S keep z_j = 0, so x and z_S move as under
    S, at the same cost: the infimum over the larger input set is no larger, so
    x^T P_xx(S') x <= x^T P_xx(S) x for every x, and the traces follow. S' is stabilizable
    whenever S is (each new z_j is an integrator driven directly by v_j), so P^-(S') exists
    wherever a valid S below it does (docs/studies.md).

    A node (forced, free) is thus bounded by the value of forced | free; an include child keeps
    its parent's bound (same union), so each expansion evaluates the exclude child's bound
    and the leaves. The incumbent is the best valid leaf so far.
    """
    adj = _adjacency(problem.graph)
    forced = frozenset(req)
    free = _reduce(adj, forced, frozenset(followers), size)
    best, best_val, tick = None, None, itertools.count()
    heap = [] if free is None else [(-math.inf, -len(forced), next(tick), forced, free)]
    if heap and _is_leaf(forced, free, size):
        heap, leaf = [], _leaf_set(forced, free, size)
        v = ev([leaf])[0] if candidate_ok(problem, leaf)[0] else None
        if v is not None:
            best, best_val = leaf, v
    pruned_bound, leaf_failed = math.inf, 0

    def prunable(lb):
        return best_val is not None and lb > best_val * (1 + PRUNE_RTOL)

    while heap and len(ev.values) < node_limit:
        nodes = []
        while heap and len(nodes) < batch:
            lb, _, _, f, g = heapq.heappop(heap)
            if prunable(lb):
                pruned_bound = min(pruned_bound, lb)
                continue
            nodes.append((lb, f, g))
        leaves, inner = _expand(problem, adj, nodes, size)
        need = [tuple(sorted(f | g)) for lb, f, g in inner]
        values = ev(leaves + need)
        for s, v in zip(leaves, values):
            leaf_failed += v is None
            if _better(v, best_val):
                best, best_val = s, v
        for (lb, f, g), v in zip(inner, values[len(leaves):]):
            lb = max(lb, v) if v is not None else lb
            if prunable(lb):
                pruned_bound = min(pruned_bound, lb)
            else:
                heapq.heappush(heap, (lb, -len(f), next(tick), f, g))
    complete = not heap
    lower = min(pruned_bound, min((h[0] for h in heap), default=math.inf))
    return _bnb_entry(best, best_val, complete, lower, leaf_failed, node_limit)


def _expand(problem, adj, nodes, size):
    """The children of the tree nodes (bound, forced, free): the valid leaves among them and
    below the small subtrees (cheaper to evaluate than to bound), and the inner nodes with
    their parents' bounds."""
    leaves, inner = [], []
    for lb, f, g in nodes:
        for cf, cg in _children(adj, f, g, size):
            few = _leaves(adj, cf, cg, size, SMALL_SUBTREE)
            if few is not None:
                leaves.extend(few)
            else:
                inner.append((lb, cf, cg))
    return [s for s in leaves if candidate_ok(problem, s)[0]], inner


def _bnb_entry(best, best_val, complete, lower, leaf_failed, node_limit):
    """The search's entry: the incumbent, whether it is proven, and the smallest bound left."""
    if best is None:
        if complete:
            return {"method": "branch-and-bound", "reason": (
                "no connected set of this size satisfies Assumptions 2, 3 (controllability) "
                "and 5, or none has a computable value")}
        return {"method": "branch-and-bound", "reason": (
            f"branch and bound stopped at its limit of {node_limit} evaluations before a valid "
            "set was found")}
    lower = min(best_val, lower)
    out = {"leaders": list(best), "value": best_val, "method": "branch-and-bound",
           "proven_optimal": complete and not leaf_failed, "lower_bound": float(lower)}
    if leaf_failed:
        out["reason"] = (f"{leaf_failed} valid set(s) could not be evaluated: not proven "
                         "optimal")
    elif not complete:
        out["reason"] = (f"stopped at its limit of {node_limit} evaluations: optimal within "
                         f"[{lower:.8g}, {best_val:.8g}]")
    return out


def _greedy_swap(problem, req, followers, k, prev, ev, max_swaps, limit):
    """Greedy forward selection from the best set with k - 1 extras, then 1-swap search.

    Greedy grows through sets that may be invalid (a disconnected leader graph may need
    several nodes at once); where it ends invalid, the search starts from the best of the
    first ``limit`` connected sets instead.
    """
    base = tuple(prev) if prev is not None else tuple(req)
    extras = [i for i in base if i not in req]
    while len(extras) < k:
        cands = [tuple(sorted(req + extras + [f])) for f in followers if f not in extras]
        valid = [s for s in cands if candidate_ok(problem, s)[0]] or cands
        vals = ev(valid)
        v, s = min(((v, s) for s, v in zip(valid, vals) if v is not None),
                   default=(None, valid[0]))
        extras = [i for i in s if i not in req]
    cur = tuple(sorted(req + extras))
    if not candidate_ok(problem, cur)[0]:
        adj, forced = _adjacency(problem.graph), frozenset(req)
        free = _reduce(adj, forced, frozenset(followers), len(req) + k)
        tree = () if free is None else _walk(adj, forced, free, len(req) + k)
        start = list(itertools.islice((s for s in tree if candidate_ok(problem, s)[0]), limit))
        if not start:
            return {"method": "greedy + 1-swap", "reason": (
                f"no valid set with {k} extra leader(s) found by greedy forward selection or "
                "the connected-set tree (the exhaustive search was over the limit)")}
        vals = ev(start)
        cur = min(zip(start, vals), key=lambda sv: (sv[1] is None, sv[1] or 0.0))[0]
    cur_val = ev([cur])[0]
    extras = [i for i in cur if i not in req]
    local = False
    for _ in range(max_swaps):
        swaps = [tuple(sorted(req + [e for e in extras if e != out] + [inn]))
                 for out in extras for inn in followers if inn not in extras]
        valid = [s for s in swaps if candidate_ok(problem, s)[0]]
        vals = ev(valid) if valid else []
        v, s = min(((v, s) for s, v in zip(valid, vals) if v is not None), default=(None, None))
        if s is None or not _better(v, cur_val):
            local = True
            break
        cur, cur_val = s, v
        extras = [i for i in cur if i not in req]
    if cur_val is None:
        return {"method": "greedy + 1-swap", "reason": "no valid set found has a computable value"}
    return {"leaders": list(cur), "value": cur_val, "method": "greedy + 1-swap",
            "proven_optimal": False, "local_optimum": local,
            "reason": ("a local optimum under 1-swaps, not proven optimal" if local else
                       f"stopped at the cap of {max_swaps} swaps: not a local optimum")}
