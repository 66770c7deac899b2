"""Benchmark: the smallest-PSD Riccati solver against scipy.linalg.solve_continuous_are.

Same non-detectable problems (grids with vertical stripes; leaders on the two
outer columns and the top row, a = 4, so Assumptions 1-3 and 5 hold), N = n + m
from 16 to ~1000, one run, BLAS pinned to one thread. Prints, per size, the
median time of each over ``--repeat`` runs, the ratio, both relative residuals
and whether scipy failed outright.

    python benchmarks/riccati_scaling.py [--max-n 1000] [--repeat 3]
"""

import argparse
import time

import numpy as np
import scipy.linalg as sla
from threadpoolctl import threadpool_limits

from ocp import PatternProblem, care_residual, grid_graph, minimal_psd_riccati, stripes


def stripes_problem(rows, cols, layout="boundary"):
    """Vertical stripes, a = 4. ``layout`` "boundary": the two outer columns and the top row lead
    (the fewest leaders; the interior's unstable modes are steered from the boundary only, so
    ||P-|| grows exponentially with the grid); "columns": the outer columns and every fourth
    column lead (||P-|| stays moderate, so accuracy can be judged up to N ~ 1000)."""
    idx = lambda r, c: c * rows + r  # noqa: E731
    if layout == "boundary":
        leaders = [idx(r, 0) for r in range(rows)] + [idx(0, c) for c in range(1, cols - 1)] \
            + [idx(r, cols - 1) for r in range(rows)]
    else:
        lead_cols = sorted(set([0, cols - 1] + list(range(4, cols - 1, 4))))
        leaders = [idx(r, c) for c in lead_cols for r in range(rows)]
    return PatternProblem(grid_graph(rows, cols), stripes(rows, cols), leaders, 4.0)


def median_time(fn, repeat):
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(np.median(ts)), out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-n", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--layout", choices=("boundary", "columns"), default="boundary")
    args = ap.parse_args()
    if args.layout == "boundary":
        sizes = [(3, 3), (4, 5), (6, 6), (7, 7), (8, 10), (10, 12), (12, 14), (14, 16), (16, 20),
                 (20, 24), (22, 28), (24, 32), (26, 34)]
    else:
        sizes = [(6, 9), (10, 13), (14, 17), (16, 21), (20, 25), (24, 29), (28, 29)]
    print(f"{'grid':>7s} {'N':>5s} {'t_min_psd':>10s} {'t_scipy':>9s} {'ratio':>6s} "
          f"{'relres_min_psd':>14s} {'relres_scipy':>12s} {'norm_P':>9s}  status")
    with threadpool_limits(limits=1):
        for r, c in sizes:
            pr = stripes_problem(r, c, args.layout)
            if pr.N > args.max_n:
                break
            A, B, Q, R = pr.Abar, pr.Bbar, pr.Qbar, pr.R
            t1, res = median_time(lambda: minimal_psd_riccati(A, B, Q, R), args.repeat)

            def scipy_solve():
                try:
                    return sla.solve_continuous_are(A, B, Q, R)
                except (np.linalg.LinAlgError, ValueError) as exc:
                    return exc
            t2, Ps = median_time(scipy_solve, args.repeat)
            if isinstance(Ps, Exception):
                rs, note = float("nan"), f"scipy failed: {str(Ps)[:50]}"
            else:
                rs = np.linalg.norm(care_residual(A, B, Q, R, Ps)) / np.linalg.norm(Ps)
                note = ""
            print(f"{r:>3d}x{c:<3d} {pr.N:5d} {t1:10.3f} {t2:9.3f} {t1 / t2:6.2f} "
                  f"{res.relative_residual:14.2e} {rs:12.2e} "
                  f"{np.linalg.norm(res.P, 2) if res.P is not None else float('nan'):9.2e}  "
                  f"{res.status} {res.method} {note}"
                  + ("" if res.status == "optimal" else f" [{'; '.join(res.notes)}]"),
                  flush=True)


if __name__ == "__main__":
    main()
