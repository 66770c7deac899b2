"""The paper's assumptions as diagnostics a person can act on.

Assumption 1: G connected. Assumption 2: a pattern equilibrium exists.
Assumption 3: (-L + aI, B) controllable and (-L + aI, Q) observable.
Assumption 5: the leader graph G_l connected.

-L + aI and Q are symmetric, so controllability and observability are
decided by the PBH test on orthonormal eigenspaces (:func:`ocp.linalg.pbh_symmetric`),
never by the rank of a Krylov matrix, which is numerically wrong already for
a 5 x 5 grid.
"""

from dataclasses import dataclass

import numpy as np

from .linalg import DEFAULT_RTOL, pbh_symmetric

__all__ = ["Diagnostic", "check_assumptions", "ASSUMPTION_KEYS"]

ASSUMPTION_KEYS = ("connected", "pattern_equilibrium", "controllable", "observable",
                   "leader_graph_connected")


@dataclass(frozen=True)
class Diagnostic:
    """One assumption: whether it holds, which paper item it is, and what to do."""

    key: str
    label: str
    holds: bool
    detail: str

    def to_dict(self):
        return {"holds": bool(self.holds), "detail": self.detail}


def _nodes(idx):
    return ", ".join(str(i + 1) for i in idx)


def _mode_text(V, limit=3):
    v = V[:, 0]
    top = np.argsort(-np.abs(v))[:limit]
    return "mode supported on nodes " + _nodes(sorted(top))


def check_assumptions(problem, rtol=DEFAULT_RTOL):
    """Evaluate Assumptions 1, 2, 3 (two parts) and 5 for a PatternProblem.

    Returns
    -------
    dict
        key (see ``ASSUMPTION_KEYS``) -> :class:`Diagnostic`.
    """
    return {"connected": _connected(problem),
            "pattern_equilibrium": _pattern_equilibrium(problem),
            "controllable": _controllable(problem, rtol),
            "observable": _observable(problem, rtol),
            "leader_graph_connected": _leader_graph_connected(problem)}


def _connected(p):
    """Assumption 1."""
    g = p.graph
    if g.is_connected:
        return Diagnostic("connected", "Assumption 1: G connected", True,
                          f"G is connected ({g.n} nodes, {len(g.edges)} edges)")
    comps = g.components()
    return Diagnostic(
        "connected", "Assumption 1: G connected", False,
        f"G has {len(comps)} components ("
        + "; ".join("{" + _nodes(c) + "}" for c in comps[:4])
        + f"); Lemma 1 needs a connected G: ker Q has dimension {len(comps)} (one +-alpha "
        "block per component), so the pattern set is not one ray and the closed loop can "
        "have several zero modes, whose combination is the limit (not p alpha); add edges "
        "joining them")


def _pattern_equilibrium(p):
    """Assumption 2: ((-L + aI) alpha)_i = 0 at every follower."""
    Aa = p.A @ p.alpha
    scale = max(np.abs(p.A).sum(axis=1).max(), 1.0)
    foll = np.array(p.followers, dtype=int)
    bad = foll[np.abs(Aa[foll]) > 1e-12 * scale] if foll.size else foll
    if bad.size == 0:
        return Diagnostic(
            "pattern_equilibrium", "Assumption 2: pattern equilibrium exists", True,
            "((-L+aI) alpha)_i = 0 at every follower, so x* = alpha, u* = -B^T(-L+aI)alpha")
    vals = ", ".join(f"{i + 1}: {Aa[i]:+.4g}" for i in bad[:8])
    return Diagnostic(
        "pattern_equilibrium", "Assumption 2: pattern equilibrium exists", False,
        f"((-L+aI) alpha)_i != 0 at follower(s) {vals}; these must become leaders, "
        f"or a must change (a follower i needs a = deg_i - alpha_i sum_j alpha_j over its "
        "neighbours)")


def _controllable(p, rtol):
    """Assumption 3, first part: (-L + aI, B) controllable (PBH on the symmetric -L + aI)."""
    fail_c = pbh_symmetric(p.A, p.B.T, rtol=rtol)
    if not fail_c:
        return Diagnostic("controllable", "Assumption 3: (-L+aI, B) controllable",
                          True, "PBH rank test passes on every eigenspace of -L+aI")
    txt = "; ".join(f"eigenvalue {mu:.6g} (rank deficit {d}, {_mode_text(V)})"
                    for mu, V, d in fail_c[:4])
    return Diagnostic(
        "controllable", "Assumption 3: (-L+aI, B) controllable", False,
        f"PBH fails at {len(fail_c)} eigenvalue(s): {txt}; an eigenvector vanishes on every "
        "leader: add a leader where it is non-zero or break the symmetry of the leader set")


def _observable(p, rtol):
    """Assumption 3, second part: (-L + aI, Q) observable."""
    fail_o = pbh_symmetric(p.A, p.Q, rtol=rtol)
    if not fail_o:
        return Diagnostic("observable", "Assumption 3: (-L+aI, Q) observable", True,
                          "PBH rank test passes on every eigenspace of -L+aI")
    txt = "; ".join(f"eigenvalue {mu:.6g} (rank deficit {d})" for mu, V, d in fail_o[:4])
    why = ("ker Q has one direction per component of G, and the modes along them are "
           "invisible to the cost" if not p.graph.is_connected else
           "alpha is an eigenvector of L (ker Q = span alpha), so plain LQ could reach this "
           "pattern; the integrator construction is not needed")
    return Diagnostic("observable", "Assumption 3: (-L+aI, Q) observable", False,
                      f"PBH fails at {txt}: {why}")


def _leader_graph_connected(p):
    """Assumption 5: the leader graph G_l connected."""
    lg = p.leader_graph
    title = "Assumption 5: leader graph connected"
    if lg.is_connected and p.m == 1:
        return Diagnostic(
            "leader_graph_connected", title, True,
            "a single leader: G_l is one node (L_1 = 0, lambda_2 undefined), so the observer "
            "has no coupling and chi plays no role")
    if lg.is_connected:
        return Diagnostic("leader_graph_connected", title, True,
                          f"G_l is connected, lambda_2(L_1) = {p.lambda2:.6g}")
    comps = [[p.leaders[j] for j in c] for c in lg.components()]
    return Diagnostic(
        "leader_graph_connected", title, False,
        f"G_l has {len(comps)} components ("
        + "; ".join("{" + _nodes(c) + "}" for c in comps[:4]) + "); add leaders that join them")
