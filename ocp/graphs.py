"""Undirected interaction graphs, their Laplacians and the leader graph (Section 2).

Nodes are 0-based inside the code; scenario files and printed output use the
paper's 1-based numbering. Grids are numbered column-major, "from top to
bottom and from left to right": node k (1-based) of an r x c grid sits at row
(k-1) mod r, column (k-1) div r (docs/paper-errata.md, item 9).
"""

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from .errors import GraphError

__all__ = ["Graph", "grid_graph", "path_graph", "cycle_graph", "edge_graph",
           "leader_graph", "algebraic_connectivity", "connecting_nodes", "boundary_nodes"]


@dataclass(frozen=True)
class Graph:
    """An undirected simple graph on nodes 0..n-1.

    Attributes
    ----------
    n : int
        Number of nodes.
    edges : tuple of (int, int)
        Undirected edges, 0-based, each with i < j, sorted.
    kind : str
        How it was built ("grid", "path", "cycle", "edges", "induced").
    shape : tuple or None
        (rows, cols) for grids, used to draw patterns as heat maps.
    """

    n: int
    edges: tuple
    kind: str = "edges"
    shape: tuple = None

    @property
    def adjacency(self):
        """Adjacency matrix A (n x n, 0/1, symmetric)."""
        A = np.zeros((self.n, self.n))
        for i, j in self.edges:
            A[i, j] = A[j, i] = 1.0
        return A

    @property
    def degree(self):
        """Degree matrix D."""
        return np.diag(self.adjacency.sum(axis=1))

    @property
    def laplacian(self):
        """Laplacian L = D - A."""
        A = self.adjacency
        return np.diag(A.sum(axis=1)) - A

    def to_networkx(self):
        """The graph as a ``networkx.Graph`` (imported here: only a layout needs it)."""
        import networkx as nx
        G = nx.Graph()
        G.add_nodes_from(range(self.n))
        G.add_edges_from(self.edges)
        return G

    @property
    def is_connected(self):
        return self.n > 0 and len(self.components()) == 1

    def components(self):
        """Connected components as sorted lists of 0-based nodes, ordered by their least node."""
        if self.n == 0:
            return []
        E = np.array(self.edges, dtype=int).reshape(-1, 2)
        A = sp.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(self.n, self.n))
        _, label = connected_components(A, directed=False)
        comps = {}
        for node, c in enumerate(label):
            comps.setdefault(int(c), []).append(node)
        return sorted(comps.values())

    def positions(self):
        """(row, col) of each node for grids, else a spring layout (seeded)."""
        if self.kind == "grid":
            r = self.shape[0]
            return {k: (k % r, k // r) for k in range(self.n)}
        import networkx as nx
        pos = nx.spring_layout(self.to_networkx(), seed=0)
        return {k: (float(-p[1]), float(p[0])) for k, p in pos.items()}


def _normalise_edges(n, edges):
    out = set()
    for e in edges:
        i, j = int(e[0]), int(e[1])
        if not (0 <= i < n and 0 <= j < n):
            raise GraphError(f"edge ({i + 1}, {j + 1}) names a node outside 1..{n}")
        if i == j:
            raise GraphError(f"edge ({i + 1}, {j + 1}) is a self-loop")
        if (min(i, j), max(i, j)) in out:
            # the graph is simple and unweighted: a repeat is a typo, not a weight
            raise GraphError(f"edge ({i + 1}, {j + 1}) is given twice")
        out.add((min(i, j), max(i, j)))
    return tuple(sorted(out))


def grid_graph(rows, cols):
    """The rows x cols 4-neighbour grid, numbered column-major (docs/paper-errata.md, item 9)."""
    if rows < 1 or cols < 1:
        raise GraphError(f"grid needs rows, cols >= 1, got {rows} x {cols}")
    idx = lambda r, c: c * rows + r  # noqa: E731  column-major
    edges = []
    for c in range(cols):
        for r in range(rows):
            if r + 1 < rows:
                edges.append((idx(r, c), idx(r + 1, c)))
            if c + 1 < cols:
                edges.append((idx(r, c), idx(r, c + 1)))
    return Graph(rows * cols, _normalise_edges(rows * cols, edges), "grid", (rows, cols))


def path_graph(n):
    """Path 1-2-...-n."""
    if n < 1:
        raise GraphError(f"path needs n >= 1, got {n}")
    return Graph(n, tuple((i, i + 1) for i in range(n - 1)), "path")


def cycle_graph(n):
    """Cycle 1-2-...-n-1."""
    if n < 3:
        raise GraphError(f"cycle needs n >= 3, got {n}")
    return Graph(n, _normalise_edges(n, [(i, (i + 1) % n) for i in range(n)]), "cycle")


def edge_graph(n, edges):
    """Graph on n nodes from 0-based edges."""
    if n < 1:
        raise GraphError(f"graph needs n >= 1, got {n}")
    return Graph(n, _normalise_edges(n, edges), "edges")


def leader_graph(graph, leaders):
    """The induced subgraph G_l on the leader set, relabelled 0..m-1 in leader order.

    Leader j of the returned graph is node ``leaders[j]`` of ``graph``, so the
    Laplacian L_1 of G_l is indexed like z and the observers.
    """
    pos = {v: j for j, v in enumerate(leaders)}
    edges = [(pos[i], pos[j]) for i, j in graph.edges if i in pos and j in pos]
    return Graph(len(leaders), _normalise_edges(len(leaders), edges), "induced")


def algebraic_connectivity(graph):
    """lambda_2 of the Laplacian (second smallest eigenvalue; 0 if disconnected or n = 1)."""
    if graph.n < 2:
        return 0.0
    w = np.linalg.eigvalsh(graph.laplacian)
    return float(max(w[1], 0.0))


def connecting_nodes(graph, nodes):
    """Nodes to add to ``nodes`` so that the induced subgraph becomes connected.

    Components of the induced subgraph are joined one at a time, each time along a
    shortest path in G from the component holding the smallest node to the nearest other
    component (ties broken by the smaller node numbers), so the result is deterministic.
    This is the shortest-path heuristic for the Steiner tree problem: it adds at most twice
    the fewest nodes needed, not always the fewest. Raises GraphError when ``nodes`` lie
    in different components of G.
    """
    from collections import deque

    chosen = set(int(i) for i in nodes)
    adj = [[] for _ in range(graph.n)]
    for i, j in graph.edges:
        adj[i].append(j)
        adj[j].append(i)
    for a in adj:
        a.sort()
    added = []
    while True:
        sub = leader_graph(graph, sorted(chosen))
        comps = [sorted(sorted(chosen)[k] for k in c) for c in sub.components()]
        if len(comps) <= 1:
            return added
        comps.sort(key=lambda c: c[0])
        start = set(comps[0])
        # BFS from the first component; stop at the first node of another component
        prev = {v: None for v in start}
        queue = deque(sorted(start))
        hit = None
        while queue and hit is None:
            v = queue.popleft()
            for w in adj[v]:
                if w in prev:
                    continue
                prev[w] = v
                if w in chosen:
                    hit = w
                    break
                queue.append(w)
        if hit is None:
            raise GraphError("the nodes lie in different components of G: no path joins them")
        v = prev[hit]
        while v is not None and v not in start:
            chosen.add(v)
            added.append(v)
            v = prev[v]


def boundary_nodes(graph):
    """The nodes on the boundary of a grid graph (first and last row and column)."""
    if graph.kind != "grid":
        raise GraphError(f"boundary nodes need a grid graph, got kind {graph.kind!r}")
    rows, cols = graph.shape
    return [k for k in range(graph.n) if k % rows in (0, rows - 1) or k // rows in (0, cols - 1)]
