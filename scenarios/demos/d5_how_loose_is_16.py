# %% [markdown]
# # Demo 5: how loose (16) is
#
# The bound (16) stacks two relaxations on the exact stability condition of Ŵ(χ): the
# λ₂(L₁) relaxation of the coupling term and a λ_max over-bound of the Schur complement
# (15). The ladder removes them one at a time: the exact Lyapunov condition (14) for the
# paper's T (a generalised eigenvalue problem), then the true threshold of Ŵ(χ) by
# bisection. The bars are effective gains χ·λ_max(T⁻¹) on a log axis.

# %%
SCENARIO = "paper_3x3"   # the one value to change: any bundled scenario with two or more leaders

# %%
from lmi.closed_form import closed_form_fixed_T
from ocp import minimal_psd_riccati
from ocp.observer import (design_observer, effective_gain, paper_chi_bound,
                          stability_threshold)
from scenarios import load_scenario


def lesson(scenario=SCENARIO):
    pr = load_scenario(scenario).problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    des = design_observer(pr, ric.P)
    rungs = {"bound (16)": paper_chi_bound(des),
             "exact condition (14), paper's T": closed_form_fixed_T(des, pr.N)[0],
             "true threshold of W(chi)": stability_threshold(pr, des).threshold}
    return {"rungs": rungs, "effective": {k: effective_gain(v, [des.T]) for k, v in rungs.items()}}


# %%
def figures(facts, outdir="demo_figures"):
    import matplotlib.pyplot as plt

    from scenarios.demos._common import save
    names = list(facts["effective"])
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.bar(range(len(names)), [facts["effective"][k] for k in names],
           color=["tab:red", "tab:orange", "tab:green"])
    ax.set_yscale("log")
    ax.set_xticks(range(len(names)), names, rotation=15, ha="right", fontsize=8)
    ax.set_ylabel("effective gain chi * lambda_max(T^-1)")
    ax.set_title("the chi ladder")
    return [save(fig, outdir, "d5_ladder.png")]


# %%
def main(outdir="demo_figures", scenario=SCENARIO):
    facts = lesson(scenario)
    figures(facts, outdir)
    thr = facts["rungs"]["true threshold of W(chi)"]
    for name, v in facts["rungs"].items():
        print(f"{name:34s} chi = {v:12.6g}  ({v / thr:9.1f} x threshold)")
    return facts


if __name__ == "__main__":
    main()
