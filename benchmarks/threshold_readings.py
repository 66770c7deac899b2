"""Benchmark: one reading of W^(chi)'s stability, the Cayley transform's Ritz values against
the dense eigenvalue problem.

On the square stripes grids the threshold search reads the sign of W^(chi)'s spectral
abscissa at each chi of its scan (eq. 26). Below the crossing every reading is unstable.
This benchmark times, at chi = 1e3 on each grid (unstable there), one reading by:

- ``dense``: ``numpy.linalg.eigvals`` of W^(chi), the rightmost eigenvalue (the reference);
- ``cayley``: :func:`ocp.linalg.cayley_eigenpairs`, two Ritz values of
  (W - I)^{-1} (W + I) by ARPACK, one dense LU of W - I;
- ``cayley, structured``: the same transform solved with through W's Kronecker and
  low-rank parts (:mod:`ocp.observer.structure`): m LU factorisations of order N and the
  Woodbury formula (the reading the scan uses from order
  :data:`ocp.observer.threshold.KRYLOV_MIN_DIM` on).

Each row gives the median seconds over ``--repeat`` runs (BLAS on one thread), the ratio to
the dense reading, the eigenvalue found and whether it decides instability beyond the
Ritz residual and the norm-wise rounding level. The design is the paper's, built from the
smallest PSD Riccati solution of each grid.

Where the norm-wise level does not decide, the reading needs the Ritz value's condition
1/|y^T x|. The ``condition`` rows time it both ways for the value found:

- ``inverse iteration``: :func:`ocp.linalg.eigenvalue_condition`, a complex LU of
  W - lam I and three solves each way (the reference);
- ``left Ritz vectors``: :meth:`ocp.linalg.CayleyPairs.conditions`, ARPACK on the
  transposed transform with the reading's own LU.

    python -m benchmarks.threshold_readings [--sizes 7,8,10] [--chi 1e3] [--repeat 3] [--json F]
"""

import argparse
import tomllib

import numpy as np
from threadpoolctl import threadpool_limits

from ocp.linalg import cayley_eigenpairs, eigenvalue_condition
from ocp.observer import design_observer, error_matrix
from ocp.observer.structure import ErrorMatrixStructure
from ocp.riccati import minimal_psd_riccati
from ocp.rounding import eigenvalue_rounding_level
from scenarios import bundled_scenarios, parse_scenario

from .common import median_seconds, write_rows


def stripes_problem(k):
    """The bundled stripes grid scenario at k rows and k columns."""
    with open(bundled_scenarios()["stripes_grid"], "rb") as fh:
        data = tomllib.load(fh)
    data["graph"] = dict(data["graph"], rows=k, cols=k)
    return parse_scenario(data, f"stripes_grid at {k} x {k}").problem


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="7,8,10")
    ap.add_argument("--chi", type=float, default=1e3)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    rows = []
    with threadpool_limits(limits=1):
        for k in map(int, args.sizes.split(",")):
            pr = stripes_problem(k)
            des = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
            W = error_matrix(pr, des, args.chi)
            level = eigenvalue_rounding_level(W)

            def dense():
                w = np.linalg.eigvals(W)
                return w[int(np.argmax(w.real))], 0.0

            structure = ErrorMatrixStructure(pr, des)

            def cayley(structured=False):
                pairs = cayley_eigenpairs(W, solver=structure.shifted(args.chi, 1.0)
                                          if structured else None)
                lam, res = pairs.values, pairs.residuals
                i = int(np.argmax(lam.real - res))
                return lam[i], res[i]
            base = None
            for name, fn in (("dense", dense), ("cayley", cayley),
                             ("cayley, structured", lambda: cayley(True))):
                sec, (lam, res) = median_seconds(fn, args.repeat)
                base = base or sec
                rows.append({"rows": k, "order": W.shape[0], "chi": args.chi, "method": name,
                             "seconds": sec, "ratio_to_dense": sec / base,
                             "eigenvalue_real": float(lam.real), "residual": float(res),
                             "decides_unstable": bool(lam.real > level + res)})
                print(f"{k:2d} x {k:<2d} order {W.shape[0]:5d}  {name:18s} {sec:8.2f} s  "
                      f"x{sec / base:6.3f}  Re lam {lam.real:.6g}  residual {res:.1e}",
                      flush=True)
            pairs = cayley_eigenpairs(W)
            i = int(np.argmax(pairs.values.real - pairs.residuals))
            base = None
            for name, fn in (("inverse iteration",
                              lambda: eigenvalue_condition(W, pairs.values[i])),
                             ("left Ritz vectors", lambda: pairs.conditions()[i])):
                sec, kappa = median_seconds(fn, args.repeat)
                base = base or sec
                rows.append({"rows": k, "order": W.shape[0], "chi": args.chi,
                             "method": f"condition: {name}", "seconds": sec,
                             "ratio_to_dense": sec / base, "condition": float(kappa)})
                print(f"{k:2d} x {k:<2d} order {W.shape[0]:5d}  condition by {name}: "
                      f"{sec:8.2f} s  x{sec / base:6.3f}  kappa {kappa:.8g}", flush=True)
    if args.json:
        write_rows(args.json, rows, command="python -m benchmarks.threshold_readings "
                   f"--sizes {args.sizes} --chi {args.chi:g} --repeat {args.repeat}")


if __name__ == "__main__":
    main()
