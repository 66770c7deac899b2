"""Known-value problems shared by the Riccati, LMI and transcription tests.

Each problem's answer is known independently of the code under test: a closed form, a
constructed optimum, or a benchmark's published solution (CAREX, Benner, Laub & Mehrmann
1995) checked against a second method in the test that uses it.
"""

import numpy as np

from ocp import PatternProblem, edge_graph, grid_graph, minimal_psd_riccati, path_graph, stripes
from ocp.observer import design_observer

__all__ = ["path_problem", "path_design", "boundary_led_stripes", "double_integrator",
           "hidden_integrators", "scalar_riccati", "carex_cases", "three_node_path", "CAREX",
           "carex", "vehicle_string", "damped_spring_chain"]


def path_problem(n=5, m=3, a=0.0):
    """A path of n agents, alpha = (1, ..., 1, -1), the last m agents lead.

    With a = 0 the followers sit at a pattern equilibrium (Assumption 2), and the leader
    graph is a path of m nodes, so lambda_2(L_1) = 2 - 2 cos(pi / m).
    """
    alpha = np.ones(n)
    alpha[-1] = -1
    return PatternProblem(path_graph(n), alpha, list(range(n - m, n)), a)


def design_of(pr):
    """The paper's observer design of ``pr`` from its smallest PSD Riccati solution."""
    return design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)


def path_design(n, m):
    """(problem, observer design) of :func:`path_problem` with P^- solved."""
    pr = path_problem(n, m)
    return pr, design_of(pr)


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


# --- the CAREX collection -----------------------------------------------------------------
# P. Benner, A. J. Laub, V. Mehrmann, "A collection of benchmark examples for the numerical
# solution of algebraic Riccati equations I: continuous-time case", TU Chemnitz-Zwickau,
# SPC 95_22, 1995, with the default parameters; numbered 1-20 as scipy's tests number them.

def vehicle_string(l=20, q=10.0, r=1.0):
    """A string of l high-speed vehicles (CAREX 15): states [v_1, d_12, v_2, ..., v_l],
    v_i' = -v_i + u_i, d_{i,i+1}' = v_i - v_{i+1}; the distances weighted by q, the inputs
    by r. n = 2 l - 1, m = l."""
    n = 2 * l - 1
    A, B, Q = np.zeros((n, n)), np.zeros((n, l)), np.zeros((n, n))
    for i in range(l):
        A[2 * i, 2 * i] = -1.0
        B[2 * i, i] = 1.0
    for i in range(l - 1):
        A[2 * i + 1, 2 * i], A[2 * i + 1, 2 * i + 2] = 1.0, -1.0
        Q[2 * i + 1, 2 * i + 1] = q
    return A, B, Q, r * np.eye(l)


def damped_spring_chain(l=30, k=0.25, c=1.0, b=0.25):
    """l unit masses in a chain joined by springs k, each damped by c, forced at both ends
    (CAREX 19): x = [q; q'], q'' = -k L q - c q' + b (e_1 u_1 - e_l u_2), L the path
    Laplacian; Q = I, R = I. n = 2 l, m = 2."""
    L = 2 * np.eye(l) - np.eye(l, k=1) - np.eye(l, k=-1)
    L[0, 0] = L[-1, -1] = 1.0
    A = np.block([[np.zeros((l, l)), np.eye(l)], [-k * L, -c * np.eye(l)]])
    B = np.zeros((2 * l, 2))
    B[l, 0], B[2 * l - 1, 1] = b, -b
    return A, B, np.eye(2 * l), np.eye(2)


def _scipy_data(k):
    """The CAREX example that scipy's own tests ship as data (their parameters fixed)."""
    from pathlib import Path

    import scipy
    d = np.load(Path(scipy.__file__).parent / "linalg" / "tests" / "data" / f"carex_{k}_data.npz")
    return d["A"], d["B"], d["Q"], np.atleast_2d(d["R"])


def _c(*rows):
    return np.array(rows, dtype=float)


def carex(k):
    """(A, B, Q, R) of CAREX example k (1..20) with its default parameters."""
    if k in (6, 18, 20):
        return _scipy_data(k)
    if k == 15:
        return vehicle_string()
    if k == 19:
        return damped_spring_chain()
    Q3 = _c([2.313, 2.727, 0.688, 0.023], [2.727, 4.271, 1.148, 0.323],
            [0.688, 1.148, 0.313, 0.102], [0.023, 0.323, 0.102, 0.083])
    T = _c([1, -2, -2], [-2, 1, -2], [-2, -2, 1])
    return {
        1: (np.diag([1.0], 1), _c([0], [1]), np.diag([1.0, 2.0]), np.eye(1)),
        2: (_c([4, 3], [-4.5, -3.5]), _c([1], [-1]), _c([9, 6], [6, 4]), np.eye(1)),
        3: (_c([0, 1, 0, 0], [0, -1.89, 0.39, -5.53], [0, -0.034, -2.98, 2.43],
               [0.034, -0.0011, -0.99, -0.21]),
            _c([0, 0], [0.36, -1.6], [-0.95, -0.032], [0.03, 0]), Q3, np.eye(2)),
        4: _carex4(),
        5: _carex5(),
        7: (_c([1, 0], [0, -2]), _c([1e-6], [0]), np.ones((2, 2)), np.eye(1)),
        8: (np.diag([-0.1, -0.02]), _c([0.1, 0], [0.001, 0.01]), _c([100, 1000], [1000, 10000]),
            np.ones((2, 2)) + np.diag([1e-6, 0.0])),
        9: (_c([0, 1e6], [0, 0]), _c([0], [1]), np.eye(2), np.eye(1)),
        10: (_c([1.0000001, 1], [1, 1.0000001]), np.eye(2), np.eye(2), np.eye(2)),
        11: (_c([3, 1], [4, 2]), _c([1], [1]), _c([-11, -5], [-5, -2]), np.eye(1)),
        12: (_c([7e6, 2e6, 0], [2e6, 6e6, -2e6], [0, -2e6, 5e6]) / 3, np.eye(3),
             T @ np.diag([1e-6, 1.0, 1e6]) @ T / 9, 1e6 * np.eye(3)),
        13: (_c([0, 0.4, 0, 0], [0, 0, 0.345, 0], [0, -0.524e6, -0.465e6, 0.262e6],
                [0, 0, 0, -1e6]), _c([0], [0], [0], [1e6]), np.diag([1.0, 0, 1, 0]), np.eye(1)),
        14: (_c([-1e-6, 1, 0, 0], [-1, -1e-6, 0, 0], [0, 0, 1e-6, 1], [0, 0, -1, 1e-6]),
             np.ones((4, 1)), np.ones((4, 4)), np.eye(1)),
        16: (np.eye(64, k=-1) - 2 * np.eye(64) + np.eye(64, k=1)
             + np.rot90(np.diag(np.r_[1.0, np.zeros(62), 1.0])), np.eye(64), np.eye(64),
             np.eye(64)),
        17: (np.eye(21, k=1), np.flipud(np.eye(21, 1)), np.outer(np.eye(21)[0], np.eye(21)[0]),
             np.eye(1)),
    }[k]


def _carex4():
    A = np.zeros((8, 8))
    d = [-0.991, -1.051, -1.118, -1.548, -1.64, -1.721, -1.823, -1.943]
    up = [0.529, 0.596, 0.596, 0.718, 0.799, 0.901, 1.021]
    lo = [0.522, 0.522, 0.522, 0.922, 0.922, 0.922, 0.922]
    A[np.arange(8), np.arange(8)] = d
    A[np.arange(7), np.arange(1, 8)] = up
    A[np.arange(1, 8), np.arange(7)] = lo
    B = _c([3.84, 4.00, 37.60, 3.08, 2.36, 2.88, 3.08, 3.00],
           [-2.88, -3.04, -2.80, -2.32, -3.32, -3.82, -4.12, -3.96]).T * 0.001
    Q = np.eye(8) * np.r_[1, 1, 1, 1, 0.1, 0.1, 0.1, 0.1]
    Q[0, 4] = Q[4, 0] = 0.5
    Q[0, 7] = Q[7, 0] = 0.1
    Q[1, 4] = Q[4, 1] = 0.1
    Q[2, 5] = Q[5, 2] = 0.5
    return A, B, Q, np.eye(2)


def _carex5():
    A = _c([-4.019, 5.120, 0, 0, -2.082, 0, 0, 0, 0.870],
           [-0.346, 0.986, 0, 0, -2.340, 0, 0, 0, 0.970],
           [-7.909, 15.407, -4.069, 0, -6.450, 0, 0, 0, 2.680],
           [-21.816, 35.606, -0.339, -3.870, -17.800, 0, 0, 0, 7.390],
           [-60.196, 98.188, -7.907, 0.340, -53.008, 0, 0, 0, 20.400],
           [0, 0, 0, 0, 94.000, -147.200, 0, 53.200, 0],
           [0, 0, 0, 0, 0, 94.000, -147.200, 0, 0],
           [0, 0, 0, 0, 0, 12.800, 0, -31.600, 0],
           [0, 0, 0, 0, 12.800, 0, 0, 18.800, -31.600])
    B = np.zeros((9, 3))
    B[:5] = _c([0.010, -0.011, -0.151], [0.003, -0.021, 0], [0.009, -0.059, 0],
               [0.024, -0.162, 0], [0.068, -0.445, 0])
    return A, B, np.eye(9), np.eye(3)


#: The CAREX numbers whose Q is positive semi-definite as printed (3, 4 and 11 are not:
#: their smallest eigenvalues are -5e-4, -0.14 and -13).
CAREX = tuple(k for k in range(1, 21) if k not in (3, 4, 11))
