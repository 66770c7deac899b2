# %% [markdown]
# # Demo 4: what the distributed observer does
#
# Each leader sees only its own x_i and z_j (eq. (8)) and talks to its neighbours in the
# leader graph; the estimation errors obey ė = Ŵ(χ)e (eq. (26)). Above the exact stability
# threshold of Ŵ(χ) every estimate converges to the true state (Theorem 2); below it the
# errors grow. The paper's sufficient bound (16) lies far above the threshold.

# %%
FACTORS = (0.5, 2.0)   # the one value to change: chi as multiples of the exact threshold

# %%
import numpy as np

from ocp import minimal_psd_riccati
from ocp.linalg import spectral_abscissa
from ocp.observer import (design_observer, error_matrix, paper_chi_bound, simulate_distributed,
                          stability_threshold)
from scenarios import load_scenario


def lesson(factors=FACTORS, t_final=100.0):
    sc = load_scenario("paper_3x3")
    pr = sc.problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    des = design_observer(pr, ric.P)
    thr = stability_threshold(pr, des).threshold
    runs = {}
    for f in factors:
        t, _, e, _ = simulate_distributed(pr, des, f * thr, sc.xbar0, sc.observer.xhat0,
                                          t_final, 200)
        norms = np.linalg.norm(e, axis=(1, 2))
        runs[f] = {"t": t, "error": norms, "ratio": float(norms[-1] / norms[0])}
    chis = np.logspace(np.log10(thr) - 1.5, np.log10(thr) + 2, 60)
    abscissa = [spectral_abscissa(error_matrix(pr, des, c)) for c in chis]
    return {"threshold": thr, "bound_16": paper_chi_bound(des), "runs": runs, "chis": chis,
            "abscissa": np.array(abscissa)}


# %%
def figures(facts, outdir="demo_figures"):
    import matplotlib.pyplot as plt

    from scenarios.demos._common import save
    thr = facts["threshold"]
    fig, ax = plt.subplots(figsize=(6, 3.6))
    for f, r in facts["runs"].items():
        ax.semilogy(r["t"], np.maximum(r["error"], 1e-300), label=f"chi = {f:g} x threshold")
    ax.set_xlabel("time t")
    ax.set_ylabel("|e(t)| (all leaders)")
    ax.set_title("estimation errors below and above the threshold")
    ax.legend(fontsize=8)
    p1 = save(fig, outdir, "d4_errors.png")
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.semilogx(facts["chis"], facts["abscissa"], "-")
    ax.axhline(0, color="0.5", lw=0.8)
    ax.axvline(thr, color="tab:green", ls="--", label=f"exact threshold {thr:.4g}")
    ax.set_xlabel("chi")
    ax.set_ylabel("spectral abscissa of W(chi)")
    ax.set_title(f"bound (16) = {facts['bound_16']:.3g} is off the chart to the right")
    ax.legend(fontsize=8)
    return [p1, save(fig, outdir, "d4_abscissa.png")]


# %%
def main(outdir="demo_figures", factors=FACTORS):
    facts = lesson(factors)
    figures(facts, outdir)
    for f, r in facts["runs"].items():
        print(f"chi = {f:g} x threshold: |e(100)| / |e(0)| = {r['ratio']:.2e}")
    print(f"exact threshold {facts['threshold']:.6g}; bound (16) {facts['bound_16']:.6g}")
    return facts


if __name__ == "__main__":
    main()
