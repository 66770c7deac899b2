"""Benchmark: the split proofs' products through X~'s Kronecker structure against the dense ones.

In the slow-fast split's coordinates the Lyapunov matrix is X~ = [[X_s, X_sf], [X_sf^T, F]]
with F = beta (I - 1 1^T / m) (x) Z, which as rounded is I (x) (A - B) + 1 1^T (x) B. Two of
the proofs' steps can use that structure (lmi.proofs.by_blocks):

- ``product``: X~ W~ in three-term multi-float with its bound, for a three-term W~
  (:func:`lmi.proofs.verify.mf_xw`): block row by block row with N inner terms, against the
  dense error-free product of order m(n+m);
- ``X > 0``: :func:`lmi.proofs.by_blocks.split_definite` from F's two blocks at order N,
  against its block-Jacobi congruence of the dense F.

The matrices are seeded and shaped as the stripes grids' (N = n + m, m leaders): X_s and
Z positive definite, X_sf and W~ random with W~'s entries over eight decades. Each row gives
the median seconds over ``--repeat`` runs (BLAS on one thread), the ratio to the dense
method, and a check that both agree: the products within the sum of their bounds, the
verdicts the same.

    python -m benchmarks.structured_products [--grids 7,8] [--repeat 3] [--json F]
"""

import argparse

import numpy as np
from threadpoolctl import threadpool_limits

from lmi.proofs.by_blocks import split_definite
from lmi.proofs.verify import mf_xw
from ocp.multifloat import mf_renormalise, multifloat
from ocp.rounding import MULTIFLOAT_REL

from .common import median_seconds, write_rows

SEED = 20261225
#: (grid rows, N = n + m, m) of the stripes grids.
GRIDS = {7: (76, 17), 8: (86, 22), 10: (128, 28)}


def split_matrices(N, m, seed=SEED):
    """(X~, W~): the split's Lyapunov matrix as the links build it, and a three-term W~."""
    rng = np.random.default_rng(seed + N)
    n = N * m
    G = rng.normal(size=(N, N))
    Z = G @ G.T / N + np.eye(N)
    beta = 1e6
    F = beta * np.kron(np.eye(m - 1) - 1.0 / m, Z)
    Xsf = rng.normal(size=(N, n - N))
    Xs = Xsf @ np.linalg.solve(F, Xsf.T) + np.eye(N)
    X = np.block([[Xs, Xsf], [Xsf.T, F]])
    X = (X + X.T) / 2
    W = multifloat(tuple(rng.normal(size=(n, n)) * 10.0 ** rng.integers(-4, 4, size=(n, n))
                         * 2.0 ** (-53 * k) for k in range(3)), 3, renormalise=True)
    return X, W


def rows_for(rows, repeat):
    N, m = GRIDS[rows]
    X, W = split_matrices(N, m)
    out = []
    dense_s, (Pd, bd) = median_seconds(lambda: mf_xw((X,), W, None), repeat)
    kron_s, (Pk, bk) = median_seconds(lambda: mf_xw((X,), W, N), repeat)
    # both enclose the same exact product: their difference, formed error-free up to the
    # renormalisation's truncation, lies within the sum of their bounds
    terms = [*Pd, *(-p for p in Pk)]
    gap = sum(np.abs(p) for p in mf_renormalise(terms, 3))
    slack = MULTIFLOAT_REL * sum(np.abs(t) for t in terms)
    agree = bool(np.all(gap <= (bd + bk + slack) * (1 + 1e-12)))
    for method, s in (("dense", dense_s), ("structured", kron_s)):
        out.append({"rows": rows, "order": N * m, "operation": "product", "method": method,
                    "seconds": s, "ratio_to_dense": s / dense_s, "agree": agree})
    dense_s, vd = median_seconds(lambda: split_definite((X,), N, fast_block=N), repeat)
    kron_s, vk = median_seconds(lambda: split_definite(X, N, fast_block=N), repeat)
    agree = vd.holds == vk.holds
    for method, s, v in (("dense", dense_s, vd), ("structured", kron_s, vk)):
        out.append({"rows": rows, "order": N * m, "operation": "X > 0", "method": method,
                    "seconds": s, "ratio_to_dense": s / dense_s, "agree": agree,
                    "proven": v.holds is True})
    return out


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--grids", default="7,8")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args()
    rows = []
    with threadpool_limits(1):
        for g in (int(x) for x in args.grids.split(",")):
            for r in rows_for(g, args.repeat):
                print(r, flush=True)
                rows.append(r)
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
