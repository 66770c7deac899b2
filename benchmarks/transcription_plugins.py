"""Benchmark: each CasADi plugin on the 7x7 stripes transcription (T_f = 20, 400 intervals).

Exact-ZOH multiple shooting, x(0) eliminated; the Riccati-ODE closed form as the
reference, all in one run with BLAS pinned to one thread. Prints set-up and solve
times (median of --repeat), the status as each solver reported it, the relative
gap to the Riccati ODE, and the ratio of each total time to the reference's.

    python benchmarks/transcription_plugins.py [--solvers hpipm,ipopt,...] [--repeat 3]
"""

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from ocp import minimal_psd_riccati
from ocp.riccati_ode import finite_horizon_value, riccati_ode_radau
from ocp.transcription import FiniteHorizonOCP, MultipleShooting, available_solvers
from scenarios import load_scenario


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="stripes_7x7")
    ap.add_argument("--Tf", type=float, default=20.0)
    ap.add_argument("--intervals", type=int, default=400)
    ap.add_argument("--solvers", default="hpipm,kkt-qr,ipopt,fatrop,osqp")
    ap.add_argument("--repeat", type=int, default=3)
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    pr = sc.problem
    with threadpool_limits(limits=1):
        ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
        ts = []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            J_T = finite_horizon_value(pr, ric.P, sc.xbar0, args.Tf)
            ts.append(time.perf_counter() - t0)
        t_ref = float(np.median(ts))
        print(f"Riccati ODE closed form: J_T = {J_T:.10g}, {t_ref:.4f} s")
        t0 = time.perf_counter()
        P_radau, ok = riccati_ode_radau(pr, args.Tf)
        t_radau = time.perf_counter() - t0
        J_radau = 0.5 * float(sc.xbar0 @ P_radau @ sc.xbar0)
        print(f"Riccati ODE by Radau (stiff, tight tolerances): J_T = {J_radau:.10g} "
              f"(rel. diff {abs(J_radau - J_T) / J_T:.1e}, {'ok' if ok else 'FAILED'}), {t_radau:.3f} s")
        fh = FiniteHorizonOCP(pr, sc.xbar0, args.Tf)
        have = set(available_solvers())
        for s in args.solvers.split(","):
            if s not in have:
                print(f"{s:8s} plugin not available")
                continue
            setups, solves, r = [], [], None
            for _ in range(args.repeat):
                r = fh.solve(MultipleShooting(args.intervals), s)
                setups.append(r.seconds_setup)
                solves.append(r.seconds_solve)
            gap = (r.cost - J_T) / J_T if r.cost is not None else float("nan")
            tot = np.median(setups) + np.median(solves)
            print(f"{s:8s} setup {np.median(setups):8.3f} s  solve {np.median(solves):8.3f} s  "
                  f"total/ref {tot / t_ref:9.1f}  solve/ref {np.median(solves) / t_ref:8.1f}  "
                  f"solve/radau {np.median(solves) / t_radau:7.2f}  "
                  f"gap {gap:.2e}  status {r.status} ({r.solver_status})", flush=True)


if __name__ == "__main__":
    main()
