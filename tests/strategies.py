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
