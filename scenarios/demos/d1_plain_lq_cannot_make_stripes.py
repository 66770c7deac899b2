"""Demo 1: why plain LQ cannot produce stripes (Section 3, before eq. 2).

Plain LQ (min int u'u + x'Qx with xdot = (-L + aI) x + B u) drives u -> 0, so a
limit x_inf must satisfy (-L + aI) x_inf = 0: it is an eigenvector of L. The
stripe pattern alpha of Example 1 is not, so plain LQ cannot rest on it.
"""

import numpy as np

from ocp import grid_graph, stripes


def main():
    g = grid_graph(7, 7)
    alpha = stripes(7, 7)
    L = g.laplacian
    Lalpha = L @ alpha
    # best eigenvalue fit: if alpha were an eigenvector, L alpha = mu alpha exactly
    mu = alpha @ Lalpha / (alpha @ alpha)
    residual = np.linalg.norm(Lalpha - mu * alpha) / np.linalg.norm(Lalpha)
    print(f"7x7 stripes: ||L alpha - mu alpha|| / ||L alpha|| = {residual:.3f} (0 for an eigenvector)")
    print("so no constant a makes (-L + aI) alpha = 0 with u = 0: plain LQ cannot hold the stripes.")
    return residual


if __name__ == "__main__":
    main()
