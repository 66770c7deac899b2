"""Patterns SP(alpha) on a graph and the pattern weight Q (Definition 1, eq. eqmatrixQ)."""

import numpy as np

from .errors import PatternError

__all__ = ["required_leaders", "validate_alpha", "stripes", "checkerboard", "pattern_weight",
           "pattern_amplitude"]


def validate_alpha(alpha, n):
    """Return alpha as a float array, checking length n and entries +-1."""
    a = np.asarray(alpha, dtype=float).ravel()
    if a.shape != (n,):
        raise PatternError(f"alpha has {a.size} entries, the graph has {n} nodes")
    if not np.all(np.abs(np.abs(a) - 1.0) == 0.0):
        bad = [i + 1 for i in np.flatnonzero(np.abs(a) != 1.0)]
        raise PatternError(f"alpha must have entries +1 or -1; entries {bad} are not")
    return a


def stripes(rows, cols, orientation="vertical"):
    """Stripe pattern on a column-major grid.

    "vertical" stripes are constant down each column and alternate across
    columns, starting with +1 in column 1: this is alpha-bar = beta_1 (x) beta_2
    of Example 1 under the paper's column-major numbering.
    """
    k = np.arange(rows * cols)
    r, c = k % rows, k // rows
    if orientation == "vertical":
        return (-1.0) ** c
    if orientation == "horizontal":
        return (-1.0) ** r
    raise PatternError(f"stripes orientation must be 'vertical' or 'horizontal', got {orientation!r}")


def checkerboard(rows, cols):
    """Checkerboard alpha-hat = beta_1 (x) beta_1 of Example 1 (+1 at node 1)."""
    k = np.arange(rows * cols)
    return (-1.0) ** (k % rows + k // rows)


def pattern_weight(graph, alpha):
    """Q = D + A^(1)(alpha) - A^(2)(alpha)  (eq. eqmatrixQ).

    A^(1) holds the edges whose ends have opposite signs, A^(2) those with
    equal signs. Q is PSD with Q alpha = 0, and for a connected graph
    ker Q = span(alpha) (Lemma 1), since x^T Q x = sum over edges of
    (x_i - alpha_i alpha_j x_j)^2.
    """
    alpha = validate_alpha(alpha, graph.n)
    Q = graph.degree.copy()
    for i, j in graph.edges:
        s = 1.0 if alpha[i] != alpha[j] else -1.0
        Q[i, j] += s
        Q[j, i] += s
    return Q


def pattern_amplitude(x, alpha):
    """Least-squares amplitude p of x ~ p * alpha, i.e. alpha^T x / n."""
    alpha = np.asarray(alpha, dtype=float)
    return float(alpha @ np.asarray(x, dtype=float) / alpha.size)


def required_leaders(graph, alpha, a):
    """The nodes that must lead for Assumption 2: those where ((-L + a I) alpha)_i != 0.

    A follower i rests on the pattern only if (-L + a I) alpha vanishes there, i.e.
    a = deg_i - alpha_i sum_{j ~ i} alpha_j. The test is exact for integer data and uses a
    tolerance of 1e-12 times the row scale otherwise.
    """
    alpha = validate_alpha(alpha, graph.n)
    A = -graph.laplacian + a * np.eye(graph.n)
    scale = max(np.abs(A).sum(axis=1).max(), 1.0)
    return [i for i in range(graph.n) if abs(A[i] @ alpha) > 1e-12 * scale]
