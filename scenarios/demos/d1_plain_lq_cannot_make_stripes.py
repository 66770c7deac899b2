# %% [markdown]
# # Demo 1: plain LQ cannot make stripes
#
# Plain LQ, min ½∫(uᵀu + xᵀQx) dt subject to ẋ = (−L + aI)x + Bu, drives u → 0, so any
# limit x∞ satisfies (−L + aI)x∞ = 0: it would be an eigenvector of L (Section 3, before
# eq. (2)). The stripes α of Example 1 are not one, so plain LQ cannot rest on them: its
# stabilizing feedback drives the state to 0 instead.
#
# Change the value below and run again (a, the self-excitation of eq. (1)).

# %%
A_SELF = 4.0          # the one value to change: a in eq. (1)

# %%
import numpy as np
import scipy.linalg as sla

from ocp import PatternProblem, grid_graph, stripes
from ocp.linalg import spectral_abscissa
from ocp.simulation import simulate_linear


def lesson(a=A_SELF, rows=7, cols=7):
    """Plain LQ on the stripes scenario: how far alpha is from an eigenvector of L, and where
    the plain-LQ loop goes from x(0) = 3 alpha + noise."""
    g, alpha = grid_graph(rows, cols), stripes(rows, cols)
    idx = lambda r, c: c * rows + r  # noqa: E731
    leaders = [idx(r, 0) for r in range(rows)] + [idx(0, c) for c in range(1, cols - 1)] \
        + [idx(r, cols - 1) for r in range(rows)]
    pr = PatternProblem(g, alpha, leaders, a)
    La = g.laplacian @ alpha
    mu = alpha @ La / (alpha @ alpha)
    residual = float(np.linalg.norm(La - mu * alpha) / np.linalg.norm(La))
    P = sla.solve_continuous_are(pr.A, pr.B, pr.Q, np.eye(pr.m))
    Acl = pr.A - pr.B @ pr.B.T @ P
    x0 = 3 * alpha + np.random.default_rng(0).normal(scale=0.5, size=pr.n)
    rate = -spectral_abscissa(Acl)      # the slowest decay of the loop
    tr = simulate_linear(Acl, x0, 12.0 / rate, n_points=300, method="expm")
    return {"problem": pr, "eigen_residual": residual, "t": tr.t, "x": tr.x, "rate": rate,
            "final_norm_ratio": float(np.linalg.norm(tr.x[-1]) / np.linalg.norm(x0))}


# %%
def figures(facts, outdir="demo_figures"):
    from scenarios.demos._common import trajectory_figure
    rows, cols = facts["problem"].graph.shape
    return [trajectory_figure(facts["t"], facts["x"], 3.0, "target pattern +-3 alpha",
                              f"plain LQ on the {rows}x{cols} stripes: x -> 0", outdir,
                              "d1_plain_lq.png")]


# %%
def main(outdir="demo_figures", a=A_SELF):
    facts = lesson(a)
    figures(facts, outdir)
    print(f"||L alpha - mu alpha|| / ||L alpha|| = {facts['eigen_residual']:.3f} (0 for an "
          "eigenvector): alpha is not an eigenvector of L")
    print(f"plain LQ: |x(T)| / |x(0)| = {facts['final_norm_ratio']:.1e} at T = 12 / (slowest "
          f"rate {facts['rate']:.3g}): the state goes to 0")
    return facts


if __name__ == "__main__":
    main()
