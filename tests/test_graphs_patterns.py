import numpy as np
import pytest
from hypothesis import given

from ocp import (GraphError, PatternError, checkerboard, cycle_graph, edge_graph,
                 grid_graph, leader_graph, path_graph, pattern_weight, stripes)
from ocp.graphs import algebraic_connectivity
from ocp.linalg import orth_kernel

from .strategies import connected_graphs


@pytest.mark.parametrize("n", [2, 3, 7, 20])
def test_path_laplacian_spectrum_closed_form(n):
    w = np.linalg.eigvalsh(path_graph(n).laplacian)
    k = np.arange(n)
    np.testing.assert_allclose(w, np.sort(2 - 2 * np.cos(np.pi * k / n)), atol=1e-12)


@pytest.mark.parametrize("n", [3, 4, 9, 16])
def test_cycle_laplacian_spectrum_closed_form(n):
    w = np.linalg.eigvalsh(cycle_graph(n).laplacian)
    k = np.arange(n)
    np.testing.assert_allclose(w, np.sort(2 - 2 * np.cos(2 * np.pi * k / n)), atol=1e-12)


def test_grid_spectrum_is_kronecker_sum_of_paths():
    w = np.linalg.eigvalsh(grid_graph(3, 5).laplacian)
    p3 = 2 - 2 * np.cos(np.pi * np.arange(3) / 3)
    p5 = 2 - 2 * np.cos(np.pi * np.arange(5) / 5)
    np.testing.assert_allclose(w, np.sort(np.add.outer(p3, p5).ravel()), atol=1e-12)


def test_grid_numbering_is_column_major():
    g = grid_graph(3, 4)
    # node k (1-based) at row (k-1) mod 3, column (k-1) div 3: node 1 touches 2 (below) and 4 (right)
    assert (0, 1) in g.edges and (0, 3) in g.edges and (2, 3) not in g.edges
    assert len(g.edges) == 3 * 3 + 2 * 4


def test_leader_path_lambda2_matches_paper():
    # paper Section 5: leaders 3,2,1,4,7,8,9 of the 3x3 grid form a 7-node path, lambda_2 = 0.198
    lg = leader_graph(grid_graph(3, 3), [2, 1, 0, 3, 6, 7, 8])
    assert sorted(lg.edges) == [(j, j + 1) for j in range(6)]
    assert algebraic_connectivity(lg) == pytest.approx(2 - 2 * np.cos(np.pi / 7), abs=1e-14)
    assert round(algebraic_connectivity(lg), 3) == 0.198


def test_named_patterns_match_example_1():
    b1 = np.array([1, -1, 1, -1, 1, -1, 1.0])
    np.testing.assert_array_equal(checkerboard(7, 7), np.kron(b1, b1))
    np.testing.assert_array_equal(stripes(7, 7, "vertical"), np.kron(b1, np.ones(7)))
    np.testing.assert_array_equal(stripes(3, 3), [1, 1, 1, -1, -1, -1, 1, 1, 1])


@given(connected_graphs())
def test_pattern_weight_kernel_is_alpha(g):
    rng = np.random.default_rng(g.n * 1000 + len(g.edges))
    alpha = rng.choice([-1.0, 1.0], g.n)
    Q = pattern_weight(g, alpha)
    # x^T Q x = sum over edges of (x_i - alpha_i alpha_j x_j)^2: PSD, Q alpha = 0
    x = rng.normal(size=g.n)
    quad = sum((x[i] - alpha[i] * alpha[j] * x[j]) ** 2 for i, j in g.edges)
    assert x @ Q @ x == pytest.approx(quad, rel=1e-12)
    np.testing.assert_allclose(Q @ alpha, 0, atol=1e-13)
    K = orth_kernel(Q)
    assert K.shape[1] == 1  # Lemma 1: connected => ker Q = span(alpha)
    assert abs(abs(K[:, 0] @ alpha) / np.sqrt(g.n) - 1) < 1e-12


def test_bad_graphs_and_patterns():
    with pytest.raises(GraphError):
        edge_graph(3, [(0, 3)])
    with pytest.raises(GraphError):
        edge_graph(3, [(1, 1)])
    with pytest.raises(PatternError):
        pattern_weight(path_graph(3), [1, 0, 1])
    with pytest.raises(PatternError):
        pattern_weight(path_graph(3), [1, 1])


def test_components_are_networkx_s():
    """Connected components and connectivity against networkx (a second implementation) on
    seeded random graphs, isolated nodes and edgeless graphs included."""
    import networkx as nx

    from ocp.graphs import Graph
    rng = np.random.default_rng(20261221)
    for _ in range(200):
        n = int(rng.integers(1, 16))
        pairs = {tuple(sorted(map(int, rng.integers(0, n, 2)))) for _ in range(int(rng.integers(0, 24)))}
        g = Graph(n, tuple(sorted(p for p in pairs if p[0] != p[1])))
        G = g.to_networkx()
        assert g.components() == sorted(sorted(c) for c in nx.connected_components(G))
        assert g.is_connected == nx.is_connected(G)
