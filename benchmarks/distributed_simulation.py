"""Benchmark: the distributed loop's simulation in its two forms, side by side.

For each scenario named, at the chi its observer section runs with (twice the exact
threshold), :func:`ocp.observer.simulate_distributed` is timed in the QZ form (the
generalised eigen-decomposition of the pencil (G, T_bar) of order mN) and in the form
"auto" picks (the slow manifold where its fast part has died out by the first sample),
BLAS on one thread, on the scenario's own horizon and 401 samples. Each form's p at the
horizon is compared with Theorem 3's limit (:func:`ocp.observer.distributed_limit`, an
LU solve of the pencil, independent of both), next to that limit's accuracy bound.

    python -m benchmarks.distributed_simulation [--scenarios stripes_grid,stripes_7x7]
                                                [--repeat 1] [--json out.json]
"""

import argparse

from threadpoolctl import threadpool_limits

from ocp import pattern_amplitude
from ocp.observer import (choose_chi, design_observer, distributed_limit, error_matrix,
                          loop_horizon, simulate_distributed, stability_threshold)
from ocp.linalg import spectral_abscissa
from scenarios import load_scenario
from scenarios.sections import core_section

from .common import median_seconds, write_rows

SCENARIOS = ("stripes_grid", "stripes_7x7", "checkerboard_7x7")


def _row(name, repeat):
    sc = load_scenario(name)
    pr = sc.problem
    core = core_section(sc)
    cl = core.closed_loop
    des = design_observer(pr, core.solution.P)
    chi, _how = choose_chi(sc.observer.chi, None, stability_threshold(pr, des), pr.m == 1)
    a = spectral_abscissa(error_matrix(pr, des, chi))
    T = loop_horizon(a, cl.slowest_rate, sc.observer.t_final)
    lim = distributed_limit(pr, des, cl.psi1_hat, chi, sc.xbar0, sc.observer.xhat0)
    row = {"scenario": name, "order": pr.m * pr.N, "chi": chi, "t_final": T,
           "accuracy_bound": lim["relative_accuracy"]}
    for form in ("qz", "auto"):
        s, (_t, xbar, _e, status) = median_seconds(
            lambda f=form: simulate_distributed(pr, des, chi, sc.xbar0, sc.observer.xhat0, T,
                                                401, form=f), repeat)
        p = pattern_amplitude(xbar[-1, :pr.n], pr.alpha)
        row[form] = {"seconds": s, "status": status,
                     "gap": abs(p - lim["coefficient"]) / abs(lim["coefficient"])}
    row["ratio"] = row["qz"]["seconds"] / row["auto"]["seconds"]
    return row


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--scenarios", default=",".join(SCENARIOS))
    ap.add_argument("--repeat", type=int, default=1, help="median of this many runs per form")
    ap.add_argument("--json", help="write the rows here (docs/data/bench/...)")
    args = ap.parse_args(argv)
    rows = []
    with threadpool_limits(limits=1):
        for name in args.scenarios.split(","):
            r = _row(name, args.repeat)
            rows.append(r)
            print(f"{name}: order {r['order']}, QZ {r['qz']['seconds']:.2f} s (gap "
                  f"{r['qz']['gap']:.1e}), auto {r['auto']['seconds']:.2f} s (gap "
                  f"{r['auto']['gap']:.1e}; {r['auto']['status'].split(' (')[0]}), "
                  f"ratio {r['ratio']:.3g}, accuracy bound {r['accuracy_bound']:.1e}")
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
