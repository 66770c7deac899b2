"""Demo 3: why P^- and not the stabilizing solution (Lemma 2).

(Abar, Qbar) is not detectable (Abar psi_1 = 0, Qbar psi_1 = 0), so no
stabilizing solution exists: scipy's CARE either fails or returns a matrix
whose closed loop pushes the pattern mode to a small negative eigenvalue,
which would drive the state to 0 instead of the pattern. P^- keeps the
zero eigenvalue exactly.
"""

import numpy as np

from ocp import compare_with_scipy_care, minimal_psd_riccati
from scenarios import load_scenario


def main():
    pr = load_scenario("paper_3x3").problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    cmp = compare_with_scipy_care(pr.Abar, pr.Bbar, pr.Qbar, pr.R, ric.P)
    print(f"P^- : eigenvalue nearest 0 = {cmp['closest_to_zero_minimal'][0]:.2e}, "
          f"|P psi_1| = {np.linalg.norm(ric.P @ pr.psi1):.1e}")
    print(f"scipy CARE: {cmp['status']}; eigenvalue nearest 0 = "
          f"{cmp['closest_to_zero_scipy'][0] if cmp['closest_to_zero_scipy'] else 'n/a'}")
    return cmp


if __name__ == "__main__":
    main()
