"""Benchmark: solve time of each chi LMI against its size m(n+m), with the scaling exponent.

Problems: paths of n nodes with alternating-end patterns built like the bundled
path_5 (alpha = [1, ..., 1, -1], a = 0, the last ``m`` nodes lead), so every
assumption holds and m(n+m) grows. Each LMI is solved with Clarabel through cvxpy
and certified; sizes stop once one solve exceeds ``--budget`` seconds. BLAS is
pinned to one thread. Prints size, seconds, certified, and the fitted exponent
of seconds ~ size^k.

    python -m benchmarks.lmi_scaling [--budget 600] [--rungs lmi_fixed_T,lmi_schur] [--min-size 112]

The paper's own problem (paper_3x3, m(n+m) = 112) is included at its size. A rung stops
at the first size whose predicted time (extrapolated from its last two sizes) exceeds the
budget, or after a solve that did. Clarabel's
factorisation runs on its own thread pool (faer, 2 threads) whatever the BLAS limit.
"""

import argparse
import time

import numpy as np
from threadpoolctl import threadpool_limits

from lmi.ladder.chi import lmi_fixed_T, lmi_schur
from lmi.ladder.codesign import codesign
from ocp import PatternProblem, minimal_psd_riccati, path_graph
from ocp.assumptions import check_assumptions
from ocp.observer import design_observer


def problem(n, m):
    alpha = np.ones(n)
    alpha[-1] = -1
    return PatternProblem(path_graph(n), alpha, list(range(n - m, n)), 0.0)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--budget", type=float, default=600.0)
    ap.add_argument("--rungs", default="lmi_schur,lmi_fixed_T,codesign_per_leader,"
                                       "codesign_per_leader_barrier,codesign_common_barrier")
    ap.add_argument("--min-size", type=int, default=0)
    args = ap.parse_args()
    every = {"lmi_schur": lmi_schur, "lmi_fixed_T": lmi_fixed_T,
             "codesign_per_leader": lambda p, d: codesign(p, d, per_leader=True),
             "codesign_common": lambda p, d: codesign(p, d, per_leader=False),
             "codesign_per_leader_barrier": lambda p, d: codesign(p, d, per_leader=True,
                                                                  solver="barrier"),
             "codesign_common_barrier": lambda p, d: codesign(p, d, per_leader=False,
                                                              solver="barrier")}
    rungs = {k: every[k] for k in args.rungs.split(",")}
    data = {k: [] for k in rungs}
    alive = set(rungs)
    from scenarios import load_scenario
    cases = [(n, m, None) for n, m in [(5, 3), (6, 4), (8, 4), (9, 5), (11, 6)]] \
        + [(None, None, "paper_3x3")] + [(n, m, None) for n, m in [(13, 7), (16, 8), (19, 9)]]
    with threadpool_limits(limits=1):
        for n, m, name in cases:
            pr = load_scenario(name).problem if name else problem(n, m)
            if pr.m * pr.N < args.min_size:
                continue
            if not all(d.holds for d in check_assumptions(pr).values()):
                print(f"{name or (n, m)}: assumptions fail, skipped")
                continue
            ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
            des = design_observer(pr, ric.P)
            size = pr.m * pr.N
            for k in list(alive):
                rows = data[k]
                if rows:
                    # predicted time from the last two sizes (exponent 6 before that: the dense
                    # KKT block has dimension ~ size^2 / 2 and is factorised densely)
                    expo = 6.0 if len(rows) < 2 else max(np.log(rows[-1][1] / rows[-2][1])
                                                         / np.log(rows[-1][0] / rows[-2][0]), 1.0)
                    pred = rows[-1][1] * (size / rows[-1][0]) ** expo
                    if pred > args.budget:
                        print(f"{k:20s} {name or 'path':9s} m(n+m) = {size:4d}  skipped: predicted "
                              f"{pred:.0f} s > budget {args.budget:.0f} s (exponent {expo:.1f})", flush=True)
                        alive.discard(k)
                        continue
                t0 = time.perf_counter()
                r = rungs[k](pr, des)
                secs = time.perf_counter() - t0
                data[k].append((size, secs))
                print(f"{k:20s} {name or 'path':9s} m(n+m) = {size:4d}  {secs:8.2f} s  "
                      f"chi {r.chi}  certified {r.certified}  ({r.solver_status})", flush=True)
                if secs > args.budget:
                    alive.discard(k)
    _summary(data)


def _summary(data):
    """The barrier against the reference it must beat (Clarabel on the same SDP), as ratios,
    and each rung's fitted exponent."""
    for ref, new in (("codesign_per_leader", "codesign_per_leader_barrier"),
                     ("codesign_common", "codesign_common_barrier")):
        both = dict(data.get(ref, [])), dict(data.get(new, []))
        for size in sorted(set(both[0]) & set(both[1])):
            print(f"{new:28s} / {ref:20s} at m(n+m) = {size:4d}: time ratio "
                  f"{both[1][size] / both[0][size]:.3f}")
    for k, rows in data.items():
        if len(rows) >= 3:
            s, t = np.log([r[0] for r in rows]), np.log([r[1] for r in rows])
            print(f"{k:20s} seconds ~ size^{np.polyfit(s[-3:], t[-3:], 1)[0]:.2f} (last three sizes), "
                  f"size^{np.polyfit(s, t, 1)[0]:.2f} (all)")


if __name__ == "__main__":
    main()
