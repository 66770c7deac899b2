"""Leader selection: the connected-set tree, the superset bound and the searches, against brute force."""

import itertools

import numpy as np
import pytest
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from ocp import PatternProblem
from ocp import leader_selection as ls
from ocp.errors import NotStabilizableError
from ocp.riccati import minimal_psd_riccati
from scenarios import load_scenario

from .strategies import connected_graphs, pattern_problems


def _connected(graph, nodes):
    """Connectivity of the induced subgraph by repeated squaring of its adjacency matrix."""
    idx = list(nodes)
    A = graph.adjacency[np.ix_(idx, idx)] + np.eye(len(idx))
    for _ in range(len(idx).bit_length()):
        A = np.minimum(A @ A, 1.0)
    return bool(A.min() > 0)


@settings(max_examples=60, deadline=None, derandomize=True)
@given(connected_graphs(3, 9), st.data())
def test_connected_supersets_are_every_connected_superset(g, data):
    req = sorted(data.draw(st.sets(st.integers(0, g.n - 1), max_size=3)))
    cand = [i for i in range(g.n) if i not in req]
    for size in range(max(1, len(req)), g.n + 1):
        want = sorted(tuple(sorted(req + list(c)))
                      for c in itertools.combinations(cand, size - len(req))
                      if _connected(g, sorted(req + list(c))))
        assert ls.connected_supersets(g, req, cand, size) == want


def test_stripes_7x7_needs_a_full_row_to_join_its_outer_columns():
    """The required leaders are the first and last columns (nodes 1-7 and 43-49); five extra
    nodes join them only as one straight row (one node in each of columns 2..6), so k = 5 has
    exactly 7 sets and k < 5 none."""
    pr = load_scenario("stripes_7x7").problem
    from ocp.pattern import required_leaders
    req = required_leaders(pr.graph, pr.alpha, pr.a)
    fol = [i for i in range(pr.n) if i not in req]
    for k in range(5):
        assert ls.connected_supersets(pr.graph, req, fol, len(req) + k) == []
    sets = ls.connected_supersets(pr.graph, req, fol, len(req) + 5)
    rows, cols = pr.graph.shape
    extra = [set(s) - set(req) for s in sets]
    assert len(sets) == rows
    assert sorted({v % rows for v in e}.pop() for e in extra) == list(range(rows))
    assert all(sorted(v // rows for v in e) == list(range(1, cols - 1)) for e in extra)


@settings(max_examples=40, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.filter_too_much])
@given(pattern_problems(3, 8), st.data())
def test_a_superset_of_leaders_never_costs_more(pr, data):
    """x^T P_xx(S') x <= x^T P_xx(S) x for S subset S': the quadratic forms, not only the
    traces, on (x, z_S) with the new integrators at zero."""
    S = sorted(pr.leaders)
    extra = data.draw(st.sets(st.sampled_from([i for i in range(pr.n) if i not in S] or [S[0]]),
                              min_size=1, max_size=3))
    S2 = sorted(set(S) | extra)
    assume(S2 != S)
    sol = []
    for lead in (S, S2):
        p = PatternProblem(pr.graph, pr.alpha, lead, pr.a, pr.r)
        try:
            ric = minimal_psd_riccati(p.Abar, p.Bbar, p.Qbar, p.R)
        except NotStabilizableError:
            # a stabilizable S keeps S' stabilizable (each new z_j is driven by v_j)
            assert lead is S
            assume(False)
        assume(ric.success)
        sol.append(ric.P)
    P, P2 = sol
    idx = list(range(pr.n)) + [pr.n + S2.index(j) for j in S]
    gap = np.linalg.eigvalsh(P - P2[np.ix_(idx, idx)])
    assert gap.min() >= -1e-9 * max(np.linalg.norm(P, 2), 1.0)


def _reachable_dim(A, B):
    """Dimension of the reachable subspace by orthonormalised block Krylov steps."""
    V = np.linalg.qr(B)[0]
    new = V
    while new.shape[1] and V.shape[1] < A.shape[0]:
        W = A @ new
        W -= V @ (V.T @ W)
        W -= V @ (V.T @ W)
        u, sv, _ = np.linalg.svd(W, full_matrices=False)
        new = u[:, sv > 1e-9 * np.linalg.norm(A, 2)]
        V = np.hstack([V, new])
    return V.shape[1]


def _brute_force(pr, k, objective):
    """The best valid set with k extra followers, checked here: a controllable pair by an
    orthonormalised Krylov basis, a connected leader graph by matrix powers."""
    A, alpha = pr.A, pr.alpha
    req = [i for i in range(pr.n) if abs((A @ alpha)[i]) > 1e-9]
    fol = [i for i in range(pr.n) if i not in req]
    best = None
    for c in itertools.combinations(fol, k):
        s = tuple(sorted(req + list(c)))
        if not _connected(pr.graph, s) or \
                _reachable_dim(A, np.eye(pr.n)[:, list(s)]) < pr.n:
            continue
        v = ls.leader_objective(pr, s, objective)[0]
        if v is not None and (best is None or v < best[0]):
            best = (v, s)
    return best


def _serial(pr, objective, calls=None):
    def evaluate(sets):
        if calls is not None:
            calls.append(len(sets))
        return [ls.leader_objective(pr, s, objective) for s in sets]
    return evaluate


@pytest.fixture(scope="module")
def grid5():
    return load_scenario("stripes_grid").problem


@pytest.fixture(scope="module")
def grid5_best5(grid5):
    return _brute_force(grid5, 5, "trace")


def test_branch_and_bound_proves_the_brute_force_optimum_above_the_limit(grid5, grid5_best5):
    """stripes_grid (5 x 5) with k = 5: 303 connected sets, over an exhaustive limit of 60."""
    _, entries, failures = ls.search_leaders(grid5, 5, _serial(grid5, "trace"), "trace",
                                             exhaustive_limit=60)
    e = entries[5]
    assert e["method"] == "branch-and-bound" and e["proven_optimal"] is True
    assert tuple(e["leaders"]) == grid5_best5[1]
    assert e["value"] == pytest.approx(grid5_best5[0], rel=1e-12)
    assert e["lower_bound"] <= e["value"] and e["failed"] == 0 and failures == []
    assert entries[4]["method"] == "exhaustive" and entries[4]["proven_optimal"] is True
    for k in range(3):
        assert entries[k]["leaders"] is None and entries[k]["proven_optimal"] is False


def test_greedy_is_beaten_and_says_it_is_a_heuristic(grid5, grid5_best5, monkeypatch):
    """Without the bound, the trace search above the limit is greedy + 1-swap: labelled as
    not proven, and here worse than the optimum that branch and bound proves."""
    monkeypatch.setattr(ls, "BOUNDED_OBJECTIVES", ())
    _, entries, _ = ls.search_leaders(grid5, 5, _serial(grid5, "trace"), "trace",
                                      exhaustive_limit=60)
    e = entries[5]
    assert e["method"] == "greedy + 1-swap" and e["proven_optimal"] is False
    assert e["local_optimum"] is True and "not proven" in e["reason"]
    assert e["value"] > grid5_best5[0] * (1 + 1e-6)


def test_gain_matches_brute_force_exhaustively_and_is_a_heuristic_above_the_limit():
    pr = load_scenario("paper_3x3").problem
    want = _brute_force(pr, 1, "gain")
    _, entries, _ = ls.search_leaders(pr, 1, _serial(pr, "gain"), "gain")
    assert entries[1]["method"] == "exhaustive" and entries[1]["proven_optimal"] is True
    assert tuple(entries[1]["leaders"]) == want[1]
    assert entries[1]["value"] == pytest.approx(want[0], rel=1e-9)
    _, entries, _ = ls.search_leaders(pr, 1, _serial(pr, "gain"), "gain", exhaustive_limit=1)
    e = entries[1]
    assert e["method"] == "greedy + 1-swap" and e["proven_optimal"] is False
    assert e["value"] >= want[0] * (1 - 1e-9)


def test_the_swap_cap_is_not_called_a_local_optimum(grid5, monkeypatch):
    monkeypatch.setattr(ls, "BOUNDED_OBJECTIVES", ())
    _, entries, _ = ls.search_leaders(grid5, 4, _serial(grid5, "trace"), "trace",
                                      exhaustive_limit=10, max_swaps=0)
    e = entries[4]
    assert e["local_optimum"] is False and "cap" in e["reason"]


def test_a_failed_evaluation_is_counted_and_the_optimum_is_not_proven():
    pr = load_scenario("paper_3x3").problem
    good = _serial(pr, "trace")
    first = []

    def evaluate(sets):
        out = good(sets)
        if not first:
            first.append(sets[0])
            out[0] = (None, "RuntimeError: worker lost")
        return out

    _, entries, failures = ls.search_leaders(pr, 1, evaluate, "trace")
    hit = [e for e in entries if e["failed"]]
    assert len(hit) == 1 and hit[0]["method"] == "exhaustive"
    assert hit[0]["proven_optimal"] is False
    assert failures == [{"extra": hit[0]["extra"], "leaders": list(first[0]),
                         "reason": "RuntimeError: worker lost"}]
