"""Study: graded-mesh multiple shooting against the Riccati ODE on a scenario's horizons.

For each T_f of the scenario's [horizons]: the uniform solve at its intervals per unit
time, then graded refinements (:func:`ocp.optimality.graded_shooting_mesh`)
until the relative gap to the closed-form Riccati ODE is <= 1e-6, all solved exactly
by the backward Riccati recursion on the KKT system (``riccati``; ``--solver kkt-qr`` for
CasADi's sparse QR) and verified (dynamics, stationarity). Prints, per horizon, J_T, J_inf, the intervals used and needed, the gap
and the seconds. This is the part of ``patternbench run`` that is too slow for the
7 x 7 scenarios' full runs (collocation and every plugin are left out).

    python -m benchmarks.shooting_refinement stripes_7x7 [--Tf 2,5,10,20,40]
"""

import argparse
import time

from threadpoolctl import threadpool_limits

from ocp import minimal_psd_riccati
from ocp.riccati_ode import finite_horizon_reference
from ocp.transcription import FiniteHorizonOCP, MultipleShooting
from scenarios import load_scenario
from ocp.optimality import SHOOTING_TARGET, refine_shooting


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--Tf", default=None, help="comma-separated horizons (default: the scenario's)")
    ap.add_argument("--solver", default="riccati")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    pr, x0 = sc.problem, sc.xbar0
    Tfs = [float(t) for t in args.Tf.split(",")] if args.Tf else list(sc.horizons.Tf)
    with threadpool_limits(limits=1):
        ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
        J_inf = 0.5 * float(x0 @ ric.P @ x0)
        print(f"{args.scenario}: N = {pr.N}, J_inf = {J_inf:.12g}", flush=True)
        prev = None
        for Tf in Tfs:
            ref = finite_horizon_reference(pr, ric.P, x0, Tf)
            J_T = ref.cost
            fh = FiniteHorizonOCP(pr, x0, Tf)
            K0 = max(int(round(sc.horizons.intervals_per_unit * Tf)), 4)
            t0 = time.perf_counter()
            r = fh.solve(MultipleShooting(K0), args.solver)
            line = [f"T_f = {Tf:g}: J_T = {J_T:.12g} ({ref.method}; closed form and Hamiltonian "
                    f"steps {ref.spread:.1e} apart) (J_inf - J_T)/J_inf = {(J_inf - J_T) / J_inf:.2e}"
                    f"{'' if prev is None or J_T >= prev else ' NOT INCREASING'}",
                    f"  uniform {K0}: {r.status}, gap {(r.cost - J_T) / J_T if r.cost else float('nan'):.2e}"]
            r, steps, note = refine_shooting(fh, r, J_T, args.solver)
            for rs, secs in steps:
                line.append(f"  graded {rs.intervals}: {rs.status}, gap "
                            f"{(rs.cost - J_T) / J_T if rs.cost else float('nan'):.2e}, "
                            f"set-up {rs.seconds_setup:.1f} s, solve {rs.seconds_solve:.1f} s")
            if note:
                line.append(f"  {note}")
            line.append(f"  total {time.perf_counter() - t0:.1f} s; meets 1e-6: "
                        f"{bool(r.success and abs(r.cost - J_T) / J_T <= SHOOTING_TARGET)}")
            print("\n".join(line), flush=True)
            prev = J_T


if __name__ == "__main__":
    main()
