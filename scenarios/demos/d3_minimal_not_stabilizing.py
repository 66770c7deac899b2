# %% [markdown]
# # Demo 3: the smallest PSD solution, not the stabilizing one
#
# (Ā, Q̄) is not detectable (Āψ₁ = 0 and Q̄ψ₁ = 0), so the Riccati equation (7) has no
# stabilizing solution; its value function is the *smallest* PSD solution P⁻ (Lemma 2),
# which keeps the closed loop's zero eigenvalue along ψ₁ — the pattern mode. Regularise the
# cost, Q̄ + εI: now a stabilizing solution P_ε exists, its closed loop has no zero
# eigenvalue (the state would go to 0, not to the pattern), and its cost ½x̄ᵀP_εx̄ exceeds
# J∞ = ½x̄ᵀP⁻x̄, approaching it as ε → 0.

# %%
EPSILONS = (1e-1, 1e-2, 1e-3, 1e-4, 1e-5, 1e-6)   # the one value to change: the regularisations

# %%
import numpy as np
import scipy.linalg as sla

from ocp import minimal_psd_riccati
from scenarios import load_scenario


def lesson(epsilons=EPSILONS):
    sc = load_scenario("paper_3x3")
    pr, x0 = sc.problem, sc.xbar0
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    J_inf = 0.5 * float(x0 @ ric.P @ x0)

    def closed_loop(P):
        return np.linalg.eigvals(pr.Abar - pr.Bbar @ np.linalg.solve(pr.R, pr.Bbar.T @ P))

    rows = []
    for eps in epsilons:
        P = sla.solve_continuous_are(pr.Abar, pr.Bbar, pr.Qbar + eps * np.eye(pr.N), pr.R)
        w = closed_loop(P)
        rows.append({"eps": eps, "cost": 0.5 * float(x0 @ P @ x0), "eigenvalues": w,
                     "slowest": float(w.real.max())})
    return {"J_inf": J_inf, "eigenvalues_minimal": closed_loop(ric.P), "rows": rows,
            "zero_minimal": float(np.abs(closed_loop(ric.P)).min())}


# %%
def figures(facts, outdir="demo_figures"):
    import matplotlib.pyplot as plt

    from scenarios.demos._common import save
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.8))
    w = facts["eigenvalues_minimal"]
    a1.scatter(w.real, w.imag, s=40, marker="o", facecolors="none", edgecolors="k",
               label="P- (zero eigenvalue kept)")
    for r in facts["rows"][::2]:
        a1.scatter(r["eigenvalues"].real, r["eigenvalues"].imag, s=12,
                   label=f"stabilizing P_eps, eps = {r['eps']:.0e}")
    a1.axvline(0, color="0.6", lw=0.8)
    a1.set_xscale("symlog", linthresh=1e-3)
    a1.set_xlabel("Re (symlog)")
    a1.set_ylabel("Im")
    a1.set_title("closed-loop spectrum")
    a1.legend(fontsize=7)
    eps = np.array([r["eps"] for r in facts["rows"]])
    gap = np.array([r["cost"] - facts["J_inf"] for r in facts["rows"]])
    a2.loglog(eps, gap, "o-")
    a2.set_xlabel("regularisation eps")
    a2.set_ylabel("cost of P_eps minus J_inf")
    a2.set_title("the stabilizing solutions' cost exceeds P-'s")
    return [save(fig, outdir, "d3_minimal_vs_stabilizing.png")]


# %%
def main(outdir="demo_figures", epsilons=EPSILONS):
    facts = lesson(epsilons)
    figures(facts, outdir)
    print(f"P-: closed-loop eigenvalue nearest 0 has modulus {facts['zero_minimal']:.1e}; "
          f"J_inf = {facts['J_inf']:.8g}")
    for r in facts["rows"]:
        print(f"eps = {r['eps']:.0e}: slowest eigenvalue {r['slowest']:.3e}, cost "
              f"{r['cost']:.8g} (exceeds J_inf by {r['cost'] - facts['J_inf']:.2e})")
    return facts


if __name__ == "__main__":
    main()
