"""Hypothesis strategies: random connected graphs with a constructed pattern equilibrium."""

import numpy as np
from hypothesis import strategies as st

from ocp import PatternProblem, edge_graph


@st.composite
def connected_graphs(draw, min_n=3, max_n=9):
    n = draw(st.integers(min_n, max_n))
    # random spanning tree (Pruefer-like: attach node k to a random earlier node) plus extra edges
    parents = [draw(st.integers(0, k - 1)) for k in range(1, n)]
    edges = {(p, k) for k, p in zip(range(1, n), parents)}
    extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)), max_size=n))
    edges |= {(min(i, j), max(i, j)) for i, j in extra if i != j}
    return edge_graph(n, sorted(edges))


@st.composite
def pattern_problems(draw, min_n=3, max_n=9):
    """A connected graph, a random alpha, and leaders chosen so Assumption 2 holds.

    a is drawn from the values that let some node follow (a = deg_i - alpha_i sum
    alpha_j), and every node that cannot follow with that a becomes a leader; a
    few random extra leaders are added.
    """
    g = draw(connected_graphs(min_n, max_n))
    alpha = np.array(draw(st.lists(st.sampled_from([-1.0, 1.0]), min_size=g.n, max_size=g.n)))
    Adj = g.adjacency
    need = np.diag(Adj.sum(1)) @ np.ones(g.n) - alpha * (Adj @ alpha)
    a = float(draw(st.sampled_from(sorted(set(need.tolist())))))
    leaders = [i for i in range(g.n) if need[i] != a]
    extra = draw(st.lists(st.integers(0, g.n - 1), max_size=2))
    leaders = sorted(set(leaders) | set(extra))
    if not leaders:
        leaders = [0]
    order = draw(st.permutations(leaders))
    return PatternProblem(g, alpha, list(order), a, draw(st.sampled_from([0.5, 1.0, 2.0])))


def seeded_pattern_problems(count, seed, min_n=3, max_n=9):
    """``count`` pattern problems built as :func:`pattern_problems` builds them, from one
    seeded generator: a fixed sample for a test that counts how many cases succeed."""
    rng = np.random.default_rng(seed)
    out = []
    while len(out) < count:
        n = int(rng.integers(min_n, max_n + 1))
        edges = {(int(rng.integers(0, k)), k) for k in range(1, n)}
        for _ in range(int(rng.integers(0, n + 1))):
            i, j = (int(v) for v in rng.integers(0, n, size=2))
            if i != j:
                edges.add((min(i, j), max(i, j)))
        g = edge_graph(n, sorted(edges))
        alpha = rng.choice([-1.0, 1.0], size=n)
        Adj = g.adjacency
        need = np.diag(Adj.sum(1)) @ np.ones(n) - alpha * (Adj @ alpha)
        a = float(rng.choice(sorted(set(need.tolist()))))
        leaders = {i for i in range(n) if need[i] != a}
        leaders |= {int(v) for v in rng.integers(0, n, size=int(rng.integers(0, 3)))}
        order = [int(v) for v in rng.permutation(sorted(leaders or {0}))]
        out.append(PatternProblem(g, alpha, order, a, float(rng.choice([0.5, 1.0, 2.0]))))
    return out


def observer_cases(count, seed, min_n=3, max_n=6):
    """The first ``count`` (problem, design) pairs of :func:`seeded_pattern_problems` with two
    or more leaders whose assumptions hold and whose observer can be designed."""
    from ocp import minimal_psd_riccati
    from ocp.assumptions import check_assumptions
    from ocp.observer import ObserverDesignError, design_observer
    out = []
    for pr in seeded_pattern_problems(8 * count, seed, min_n, max_n):
        if pr.m < 2 or not all(x.holds for x in check_assumptions(pr).values()):
            continue
        try:
            des = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
        except ObserverDesignError:
            continue
        out.append((pr, des))
        if len(out) == count:
            return out
    raise AssertionError(f"only {len(out)} of the {count} observer cases asked for were found")
