"""Demo 4: what the distributed observer does (Section 4).

Each leader sees only its own x_i and z_j, and talks to its leader-graph
neighbours; with chi above the threshold every estimate converges to the
true state (Theorem 2), below it the errors grow.
"""

import numpy as np

from ocp import minimal_psd_riccati
from ocp.observer import design_observer, simulate_distributed, stability_threshold
from scenarios import load_scenario


def main():
    sc = load_scenario("paper_3x3")
    pr = sc.problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    des = design_observer(pr, ric.P)
    thr = stability_threshold(pr, des)["threshold"]
    out = {}
    for chi in (0.5 * thr, 2 * thr):
        _, _, e, _ = simulate_distributed(pr, des, chi, sc.xbar0, sc.observer.xhat0, 100.0, 3)
        ratio = np.linalg.norm(e[-1]) / np.linalg.norm(e[0])
        out[chi] = ratio
        print(f"chi = {chi:8.3f} ({chi / thr:.1f} x threshold): |e(100)| / |e(0)| = {ratio:.2e}")
    return thr, out


if __name__ == "__main__":
    main()
