"""Demo 2: the integrator z (u = z, z' = v) lets the control settle at u* != 0 (eq. 2-5).

With leaders on the two outer columns and the top row, (-L + aI) alpha vanishes
at every follower for a = 4, so x* = alpha, u* = -B'(-L + aI) alpha is an
equilibrium, and the optimal loop converges to p * alpha (Theorem 1).
"""

import numpy as np

from ocp import minimal_psd_riccati, pattern_amplitude
from ocp.closed_loop import analyse_closed_loop
from ocp.simulation import simulate_centralized
from scenarios import load_scenario


def main():
    sc = load_scenario("stripes_7x7")
    pr = sc.problem
    print("u* on the leaders:", np.round(pr.u_star, 3))
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    cl = analyse_closed_loop(pr, ric, sc.xbar0)
    tr = simulate_centralized(pr, ric.P, sc.xbar0, 40 / cl.slowest_rate, n_points=3, method="eig")
    p = pattern_amplitude(tr.x[-1, :pr.n], pr.alpha)
    print(f"predicted amplitude {cl.p_predicted:.8g}, simulated {p:.8g}")
    return cl.p_predicted, p


if __name__ == "__main__":
    main()
