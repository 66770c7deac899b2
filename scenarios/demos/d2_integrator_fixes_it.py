# %% [markdown]
# # Demo 2: the integrator fixes it
#
# With u = z, ż = v (eq. (2)) the control may settle at u* ≠ 0. For a = 4 the followers of the
# 7×7 stripes rest on α ((−L + aI)α vanishes there), so x* = α, u* = −Bᵀ(−L + aI)α is an
# equilibrium (Assumption 2), and the optimal loop v = −B̄ᵀP⁻x̄ converges to p·α with
# p = ψ̂₁ᵀx̄(0) (Theorem 1). Compare with Demo 1, where plain LQ sends the state to 0.

# %%
SEED = 11             # the one value to change: the seed of x(0), z(0)

# %%
import numpy as np

from ocp import minimal_psd_riccati, pattern_amplitude
from ocp.closed_loop import analyse_closed_loop
from ocp.simulation import simulate_centralized
from scenarios import load_scenario


def lesson(seed=SEED):
    sc = load_scenario("stripes_7x7")
    pr = sc.problem
    x0 = np.random.default_rng(seed).uniform(-5, 5, pr.N)
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    cl = analyse_closed_loop(pr, ric, x0)
    tr = simulate_centralized(pr, ric.P, x0, 15 / cl.slowest_rate, n_points=400, method="eig")
    p_sim = pattern_amplitude(tr.x[-1, :pr.n], pr.alpha)
    resid = float(np.linalg.norm(tr.x[-1, :pr.n] - p_sim * pr.alpha) / np.linalg.norm(tr.x[-1, :pr.n]))
    return {"problem": pr, "p_predicted": cl.p_predicted, "p_simulated": p_sim, "t": tr.t,
            "x": tr.x[:, :pr.n], "pattern_residual": resid}


# %%
def figures(facts, outdir="demo_figures"):
    from scenarios.demos._common import trajectory_figure
    p = facts["p_predicted"]
    return [trajectory_figure(facts["t"], facts["x"], p, f"predicted pattern +-p, p = {p:.4g}",
                              "with the integrator: the stripes are reached (Theorem 1)", outdir,
                              "d2_integrator.png")]


# %%
def main(outdir="demo_figures", seed=SEED):
    facts = lesson(seed)
    figures(facts, outdir)
    print(f"predicted amplitude {facts['p_predicted']:.8g}, simulated {facts['p_simulated']:.8g}; "
          f"distance from the pattern ray {facts['pattern_residual']:.1e}")
    return facts


if __name__ == "__main__":
    main()
