"""Benchmark: the smallest-PSD Riccati solver against scipy.linalg.solve_continuous_are.

Same non-detectable problems (grids with vertical stripes; leaders on the two
outer columns and the top row, a = 4, so Assumptions 1-3 and 5 hold), N = n + m
from 16 to ~1000, one run, BLAS pinned to one thread. Prints, per size, the
median time of each over ``--repeat`` runs, the ratio, both relative residuals
and whether scipy failed outright.

    python -m benchmarks.riccati_scaling [--max-n 1000] [--repeat 3] [--layout boundary|columns]
        [--json F]
"""

import argparse

import numpy as np
import scipy.linalg as sla
from threadpoolctl import threadpool_limits

from ocp import PatternProblem, care_residual, grid_graph, minimal_psd_riccati, stripes

from .common import median_seconds, write_rows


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


#: Grids of each layout, in size order.
SIZES = {"boundary": [(3, 3), (4, 5), (6, 6), (7, 7), (8, 10), (10, 12), (12, 14), (14, 16),
                      (16, 20), (20, 24), (22, 28), (24, 32), (26, 34)],
         "columns": [(6, 9), (10, 13), (14, 17), (16, 21), (20, 25), (24, 29), (28, 29)]}


def _scipy(A, B, Q, R):
    try:
        return sla.solve_continuous_are(A, B, Q, R)
    except (np.linalg.LinAlgError, ValueError) as exc:
        return exc


def measure(rows_, cols_, layout, repeat):
    """One row: both solvers' median seconds, their relative residuals and ||P-||."""
    pr = stripes_problem(rows_, cols_, layout)
    A, B, Q, R = pr.Abar, pr.Bbar, pr.Qbar, pr.R
    t1, res = median_seconds(lambda: minimal_psd_riccati(A, B, Q, R), repeat)
    t2, Ps = median_seconds(lambda: _scipy(A, B, Q, R), repeat)
    failed = isinstance(Ps, Exception)
    return {"grid": f"{rows_}x{cols_}", "N": pr.N, "layout": layout, "seconds": t1,
            "seconds_scipy": t2, "ratio": t1 / t2, "relative_residual": res.relative_residual,
            "relative_residual_scipy": None if failed else float(
                np.linalg.norm(care_residual(A, B, Q, R, Ps)) / np.linalg.norm(Ps)),
            "scipy_failed": str(Ps)[:80] if failed else None,
            "norm_P": float(np.linalg.norm(res.P, 2)) if res.P is not None else None,
            "status": res.status, "method": res.method}


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--max-n", type=int, default=1000)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--layout", choices=("boundary", "columns"), default="boundary")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    print(f"{'grid':>7s} {'N':>5s} {'t_min_psd':>10s} {'t_scipy':>9s} {'ratio':>6s} "
          f"{'relres_min_psd':>14s} {'relres_scipy':>12s} {'norm_P':>9s}  status")
    rows = []
    with threadpool_limits(limits=1):
        for r, c in SIZES[args.layout]:
            if stripes_problem(r, c, args.layout).N > args.max_n:
                break
            row = measure(r, c, args.layout, args.repeat)
            rows.append(row)
            rs = row["relative_residual_scipy"]
            print(f"{row['grid']:>7s} {row['N']:5d} {row['seconds']:10.3f} "
                  f"{row['seconds_scipy']:9.3f} {row['ratio']:6.2f} "
                  f"{row['relative_residual']:14.2e} {rs if rs is not None else float('nan'):12.2e} "
                  f"{row['norm_P'] or float('nan'):9.2e}  {row['status']} {row['method']}"
                  + (f" scipy failed: {row['scipy_failed']}" if row["scipy_failed"] else ""),
                  flush=True)
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
