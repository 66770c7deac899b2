"""Study: observed order of direct collocation under uniform mesh refinement.

For one horizon of a scenario, collocation (``--scheme`` radau | legendre, ``--degree``)
is solved on uniform meshes of ``--meshes`` intervals (exact KKT solve by the Riccati
recursion, ``riccati``, or ``--solver kkt-qr`` for CasADi's sparse QR; verified like every
solve), and the relative error of its optimum against the Riccati ODE's J_T (the trusted
one of the closed form and the Hamiltonian steps) gives the observed order
log(e_k / e_{k+1}) / log(K_{k+1} / K_k). With ``--radau`` the Radau integration of the
Riccati ODE (rtol 1e-11; minutes on the 7 x 7 grids) is a third reference. Errors below
the references' disagreement carry no order information and are marked. This is the
part of ``patternbench run`` too slow for the 7 x 7 scenarios' full runs.

    python -m benchmarks.collocation_order stripes_7x7 [--Tf 2] [--meshes 5,10,20,40]
"""

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from ocp import minimal_psd_riccati
from ocp.riccati_ode import finite_horizon_reference, riccati_ode_radau
from ocp.transcription import Collocation, FiniteHorizonOCP
from scenarios import load_scenario


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("scenario")
    ap.add_argument("--Tf", type=float, default=2.0)
    ap.add_argument("--meshes", default="5,10,20,40")
    ap.add_argument("--degree", type=int, default=3)
    ap.add_argument("--scheme", choices=("radau", "legendre"), default="radau")
    ap.add_argument("--solver", default="riccati")
    ap.add_argument("--radau", action="store_true", help="also integrate the Riccati ODE by Radau")
    args = ap.parse_args()
    sc = load_scenario(args.scenario)
    pr, x0 = sc.problem, sc.xbar0
    with threadpool_limits(limits=1):
        ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
        ref = finite_horizon_reference(pr, ric.P, x0, args.Tf)
        J_T, floor = ref.cost, ref.uncertainty
        line = (f"{args.scenario}: N = {pr.N}, T_f = {args.Tf:g}, J_T = {J_T:.12g} ({ref.method}; "
                f"closed form {ref.closed_form:.12g}, Hamiltonian steps {ref.hamiltonian:.12g})")
        if args.radau:
            P_rad, ok = riccati_ode_radau(pr, args.Tf)
            J_rad = 0.5 * float(x0 @ P_rad @ x0)
            floor = max(floor, abs(J_rad - J_T) / J_T)
            line += f", Radau ODE {J_rad:.12g} ({'ok' if ok else 'FAILED'})"
        print(f"{line}; reference uncertainty {floor:.1e}", flush=True)
        fh = FiniteHorizonOCP(pr, x0, args.Tf)
        prev = None
        for K in (int(k) for k in args.meshes.split(",")):
            t0 = time.perf_counter()
            r = fh.solve(Collocation(K, args.degree, args.scheme), args.solver)
            secs = time.perf_counter() - t0
            if not r.success:
                print(f"  K = {K:5d}: {r.status} ({secs:.1f} s)", flush=True)
                prev = None
                continue
            err = abs(r.cost - J_T) / J_T
            order = ""
            if prev is not None:
                k0, e0 = prev
                informative = min(err, e0) > 10 * floor
                order = f"order {np.log(e0 / err) / np.log(K / k0):5.2f}" + ("" if informative else
                                                                           " (error near reference floor)")
            print(f"  K = {K:5d}: J = {r.cost:.12g}, rel. error {err:.3e}, dynamics violation "
                  f"{r.dynamics_violation:.1e}, {secs:.1f} s  {order}", flush=True)
            prev = (K, err)
        print(f"theoretical order of the cost ({args.scheme}, degree {args.degree}): "
              f"{2 * args.degree - 1 if args.scheme == 'radau' else 2 * args.degree}", flush=True)


if __name__ == "__main__":
    main()
