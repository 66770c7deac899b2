"""Known-value problems shared by the Riccati, LMI and transcription tests.

Each problem's answer is known independently of the code under test: a closed form, a
constructed optimum, or a benchmark's published solution (CAREX, Benner, Laub & Mehrmann
1995) checked against a second method in the test that uses it.
"""

import numpy as np

from ocp import PatternProblem, edge_graph, grid_graph, minimal_psd_riccati, path_graph, stripes
from ocp.observer import design_observer

__all__ = ["path_problem", "path_design", "boundary_led_stripes", "double_integrator",
           "hidden_integrators", "scalar_riccati", "carex_cases", "three_node_path"]


def path_problem(n=5, m=3, a=0.0):
    """A path of n agents, alpha = (1, ..., 1, -1), the last m agents lead.

    With a = 0 the followers sit at a pattern equilibrium (Assumption 2), and the leader
    graph is a path of m nodes, so lambda_2(L_1) = 2 - 2 cos(pi / m).
    """
    alpha = np.ones(n)
    alpha[-1] = -1
    return PatternProblem(path_graph(n), alpha, list(range(n - m, n)), a)


def path_design(n, m):
    """(problem, observer design) of :func:`path_problem` with P^- solved."""
    pr = path_problem(n, m)
    return pr, design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)


def boundary_led_stripes(rows, cols):
    """Horizontal stripes on a rows x cols grid, a = 4, the two outer columns and the top row
    leading (column-major numbering, 0-based): every follower is at the pattern equilibrium."""
    idx = lambda r, c: c * rows + r  # noqa: E731
    leaders = ([idx(r, 0) for r in range(rows)] + [idx(0, c) for c in range(1, cols - 1)]
               + [idx(r, cols - 1) for r in range(rows)])
    return PatternProblem(grid_graph(rows, cols), stripes(rows, cols), leaders, 4.0)


def three_node_path():
    """A 3-node path, all +1, agent 1 leads, a = 0: the smallest pattern problem (N = 4)."""
    return PatternProblem(edge_graph(3, [(0, 1), (1, 2)]), np.ones(3), [0], 0.0)


def double_integrator():
    """(A, B, Q, R, P): x'' = v, cost x_1^2 + v^2; P = [[sqrt 2, 1], [1, sqrt 2]]."""
    A = np.array([[0., 1.], [0., 0.]])
    B = np.array([[0.], [1.]])
    P = np.array([[np.sqrt(2), 1.0], [1.0, np.sqrt(2)]])
    return A, B, np.diag([1., 0.]), np.eye(1), P


def hidden_integrators(q=3.0, r=2.0):
    """(A, B, Q, R, P): x1' = v1 weighted by q, x2' = v2 and x3' = x2 unobserved.

    The smallest PSD solution is P = diag(sqrt(q r), 0, 0) with a 2-dimensional unobservable
    subspace; the stabilizing solution differs on it."""
    A = np.zeros((3, 3))
    A[2, 1] = 1.0
    B = np.eye(3)[:, :2]
    return A, B, np.diag([q, 0, 0]), r * np.eye(2), np.diag([np.sqrt(q * r), 0, 0])


def scalar_riccati(a):
    """(A, B, Q, R, PSD solutions) of x' = a x + v with Q = 0: P = 0, and P = 2a if a > 0."""
    sols = [0.0] + ([2 * a] if a > 0 else [])
    return np.array([[a]]), np.eye(1), np.zeros((1, 1)), np.eye(1), sols


def carex_cases():
    """(name, A, B, Q, R, tol) of CAREX examples with (A, Q) observable: there the smallest
    PSD solution is the stabilizing one, which scipy's CARE solver computes independently."""
    yield "carex1", np.array([[0, 1], [0, 0.]]), np.array([[0], [1.]]), np.eye(2), np.eye(1), 1e-12
    yield "carex2", np.array([[4, 3], [-4.5, -3.5]]), np.array([[1], [-1.]]), \
        np.array([[9, 6], [6, 4.]]), np.eye(1), 1e-10
    eps = 1e-6
    yield "carex3-eps", np.array([[1, 0], [0, -2.]]), np.array([[eps], [0.]]), np.eye(2), \
        np.eye(1), 1e-6
