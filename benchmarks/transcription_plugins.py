"""Benchmark: each CasADi plugin on the 7x7 stripes transcription (T_f = 20, 400 intervals).

Exact-ZOH multiple shooting, x(0) eliminated; the Riccati ODE in closed form, by exact
Hamiltonian steps and (``--radau``) by a stiff integrator as the references, all in one
run with BLAS pinned to one thread. Prints set-up and solve times (median of --repeat),
the status as each solver reported it, the relative gap to the Riccati ODE, and the
ratios of each solver's times to the closed form's. ``riccati`` is the exact KKT solve by
the backward Riccati recursion (numpy, not a CasADi plugin); its "set-up" is the
factorisation, its "solve" the forward pass and iterative refinement. The assembly of
the QP (Van Loan exponentials, sparse matrices) is common to all and not counted.

    python -m benchmarks.transcription_plugins [--solvers hpipm,ipopt,...] [--repeat 3]
"""

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from ocp import minimal_psd_riccati
from ocp.riccati_ode import riccati_ode_closed_form, riccati_ode_hamiltonian, riccati_ode_radau
from ocp.transcription import FiniteHorizonOCP, MultipleShooting, available_solvers
from riccati_scaling import median_time
from scenarios import load_scenario


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--scenario", default="stripes_7x7")
    ap.add_argument("--Tf", type=float, default=20.0)
    ap.add_argument("--intervals", type=int, default=400)
    ap.add_argument("--solvers", default="riccati,hpipm,kkt-qr,ipopt,fatrop,osqp")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--radau", action="store_true", help="also time the Radau integration (minutes)")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    pr = sc.problem
    with threadpool_limits(limits=1):
        x0 = sc.xbar0

        t_are, ric = median_time(lambda: minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R), args.repeat)
        t_ref, P_c = median_time(lambda: riccati_ode_closed_form(pr, ric.P, args.Tf), args.repeat)
        J_T = 0.5 * float(x0 @ P_c @ x0)
        print(f"Riccati ODE closed form: J_T = {J_T:.10g}, {t_ref:.4f} s (it needs P-: "
              f"{t_are:.3f} s more, {(t_are + t_ref) / t_ref:.0f} x)")
        t_ham, (P_h, n_h) = median_time(lambda: riccati_ode_hamiltonian(pr, args.Tf), args.repeat)
        J_h = 0.5 * float(x0 @ P_h @ x0)
        print(f"Riccati ODE by {n_h} exact Hamiltonian steps: J_T = {J_h:.10g} "
              f"(rel. diff {abs(J_h - J_T) / J_T:.1e}), {t_ham:.4f} s = {t_ham / t_ref:.1f} x closed form")
        t_radau = float("nan")
        if args.radau:
            t0 = time.perf_counter()
            P_radau, ok = riccati_ode_radau(pr, args.Tf)
            t_radau = time.perf_counter() - t0
            J_radau = 0.5 * float(x0 @ P_radau @ x0)
            print(f"Riccati ODE by Radau (stiff, tight tolerances): J_T = {J_radau:.10g} (rel. diff "
                  f"{abs(J_radau - J_T) / J_T:.1e}, {'ok' if ok else 'FAILED'}), {t_radau:.3f} s")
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
                  f"total/hamiltonian {tot / t_ham:8.2f}  total/(ref+P-) {tot / (t_ref + t_are):8.2f}  "
                  f"solve/radau {np.median(solves) / t_radau:7.2f}  "
                  f"gap {gap:.2e}  status {r.status} ({r.solver_status})", flush=True)


if __name__ == "__main__":
    main()
