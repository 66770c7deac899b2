"""The augmented pattern-formation LQ problem (eq. 1-5).

Problem (4) with a control weight r (docs/paper-errata.md, item 6; r = 1 is eq. 3):

    min_v  J = 1/2 int_0^inf ( r ||v||^2 + x^T Q x ) dt
    s.t.   d/dt [x; z] = Abar [x; z] + Bbar v,

    Abar = [[-L + a I_n, B], [0, 0]],   Bbar = [[0_{n x m}], [I_m]]   (docs/paper-errata.md, item 1),
    Qbar = blkdiag(Q, 0_m),              Q = D + A^(1)(alpha) - A^(2)(alpha).
"""

from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .graphs import Graph, algebraic_connectivity, leader_graph
from .pattern import pattern_weight, validate_alpha

__all__ = ["PatternProblem"]


@dataclass(frozen=True)
class PatternProblem:
    """Graph, pattern, leaders and parameters of the paper's problem.

    Parameters
    ----------
    graph : Graph
    alpha : array_like, shape (n,)
        Pattern vector with entries +-1.
    leaders : sequence of int
        0-based leader nodes i_1..i_m; their order fixes the columns of B and
        the entries of z.
    a : float
        Self-dynamics constant of eq. (34).
    r : float
        Control weight (> 0).
    """

    graph: Graph
    alpha: np.ndarray
    leaders: tuple
    a: float
    r: float = 1.0

    def __post_init__(self):
        object.__setattr__(self, "alpha", validate_alpha(self.alpha, self.graph.n))
        leaders = tuple(int(i) for i in self.leaders)
        object.__setattr__(self, "leaders", leaders)
        if len(leaders) == 0:
            raise InputError("at least one leader is needed")
        if len(set(leaders)) != len(leaders):
            raise InputError("leaders must not repeat")
        if min(leaders) < 0 or max(leaders) >= self.graph.n:
            raise InputError(f"leaders must lie in 1..{self.graph.n}")
        if not (np.isfinite(self.a)):
            raise InputError("a must be finite")
        if not (np.isfinite(self.r) and self.r > 0):
            raise InputError("r must be a finite positive number")

    # --- sizes -----------------------------------------------------------
    @property
    def n(self):
        return self.graph.n

    @property
    def m(self):
        return len(self.leaders)

    @property
    def N(self):
        """Augmented state dimension n + m."""
        return self.n + self.m

    @property
    def followers(self):
        ls = set(self.leaders)
        return tuple(i for i in range(self.n) if i not in ls)

    # --- matrices (eq. 1, 5) ----------------------------------------------
    @property
    def L(self):
        return self.graph.laplacian

    @property
    def A(self):
        """Open-loop agent matrix -L + a I (eq. 1)."""
        return -self.L + self.a * np.eye(self.n)

    @property
    def B(self):
        """Leader input matrix [e_{i_1}, ..., e_{i_m}] (eq. 1)."""
        B = np.zeros((self.n, self.m))
        B[list(self.leaders), np.arange(self.m)] = 1.0
        return B

    @property
    def Q(self):
        """Pattern weight Q (eq. eqmatrixQ)."""
        return pattern_weight(self.graph, self.alpha)

    @property
    def Abar(self):
        n, m = self.n, self.m
        Ab = np.zeros((n + m, n + m))
        Ab[:n, :n] = self.A
        Ab[:n, n:] = self.B
        return Ab

    @property
    def Bbar(self):
        Bb = np.zeros((self.N, self.m))
        Bb[self.n:, :] = np.eye(self.m)
        return Bb

    def Bbar_j(self, j):
        """Column j (0-based) of Bbar, eq. (37)."""
        return self.Bbar[:, [j]]

    @property
    def Qbar(self):
        Qb = np.zeros((self.N, self.N))
        Qb[:self.n, :self.n] = self.Q
        return Qb

    @property
    def R(self):
        return self.r * np.eye(self.m)

    # --- pattern equilibrium (Assumption 2, eq. 30) -----------------------
    @property
    def equilibrium_defect(self):
        """(-L + a I) alpha restricted to the followers (zero iff Assumption 2 holds)."""
        return (self.A @ self.alpha)[list(self.followers)]

    @property
    def x_star(self):
        """x* = alpha (the pattern with unit amplitude)."""
        return self.alpha.copy()

    @property
    def u_star(self):
        """u* solving (-L + a I) x* + B u* = 0 in least squares (exact under Assumption 2)."""
        return -self.B.T @ (self.A @ self.alpha)

    @property
    def psi1(self):
        """psi_1 = [x*; u*], the zero eigenvector of Abar and of the closed loop (eq. 30)."""
        return np.concatenate([self.x_star, self.u_star])

    # --- leader graph (Section 4) -----------------------------------------
    @property
    def leader_graph(self):
        return leader_graph(self.graph, self.leaders)

    @property
    def L1(self):
        return self.leader_graph.laplacian

    @property
    def lambda2(self):
        return algebraic_connectivity(self.leader_graph)
