"""Demo 5: how loose the bound (16) is, rung by rung (the chi ladder)."""

from lmi.chi import closed_form_fixed_T
from ocp import minimal_psd_riccati
from ocp.observer import design_observer, paper_chi_bound, stability_threshold
from scenarios import load_scenario


def main():
    pr = load_scenario("paper_3x3").problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    des = design_observer(pr, ric.P)
    bound = paper_chi_bound(des)
    fixed, _ = closed_form_fixed_T(des, pr.N)
    thr = stability_threshold(pr, des)["threshold"]
    for name, v in (("bound (16)", bound), ("exact condition for the paper's T", fixed),
                    ("true stability threshold", thr)):
        print(f"{name:36s} chi = {v:12.6g}  ({v / thr:9.1f} x threshold)")
    return bound, fixed, thr


if __name__ == "__main__":
    main()
