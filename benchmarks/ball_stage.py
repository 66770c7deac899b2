"""Benchmark: the last stage of a definiteness proof, python-flint's balls against mpmath.

Where double-double cannot decide whether a symmetric matrix is positive definite (its least
eigenvalue below the rounding level of its entries), :mod:`lmi.proofs.definite` escalates to
arbitrary precision. This benchmark times, on the same seeded matrices (eigenvalues from
1e-20 to 1, a three-term multi-float, shifted by 0.9e-20), one test of each method:

- ``ball``: :func:`lmi.proofs.definite.ball_cholesky`, a blocked Cholesky factorisation in
  FLINT's ball arithmetic at 512 bits (the stage the proofs use);
- ``mpmath``: a floating-point Cholesky in mpmath at 256 bits with Rump's a-priori bound
  (the stage it replaced, kept here as the reference);
- ``flint_eig``: eigenvalue enclosures (acb_mat.eig, Rump's and van der Hoeven-Mourrain's
  certified eigensolvers in FLINT);
- ``flint_exact``: fraction-free LU in exact integers (fmpz_mat.fflu) on the matrix rounded
  to a fixed-point grid of 2^-90: Sylvester's criterion exactly.

Each is sound; each row says whether it proved the matrix positive definite, and its median
seconds over ``--repeat`` runs (BLAS on one thread). The larger sizes run the ball stage
only (``--others-max``).

    python -m benchmarks.ball_stage [--sizes 40,80,160,320] [--repeat 3] [--json F]
"""

import argparse
import math
from fractions import Fraction

import numpy as np
from threadpoolctl import threadpool_limits

from lmi.proofs.definite import _cholesky_stage, _arb_sum, ball_cholesky
from ocp.multifloat import mf_matmul
from ocp.rounding import round_up

from .common import median_seconds, write_rows

#: The least eigenvalue of the test matrices, and the shift every method tests.
LAMBDA_MIN, SHIFT = 1e-20, 0.9e-20
SEED = 20261221


def test_matrix(n, seed=SEED):
    """A symmetric three-term multi-float Q diag(lam) Q^T, lam from LAMBDA_MIN to 1."""
    rng = np.random.default_rng(seed + n)
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    lam = np.geomspace(LAMBDA_MIN, 1.0, n)
    parts = mf_matmul(mf_matmul(Q, np.diag(lam), 3), Q.T, 3)
    return tuple(np.triu(p) + np.triu(p, 1).T for p in parts)


def ball(parts):
    import flint
    with flint.ctx.workprec(512):
        A = _arb_sum(parts)
        for i in range(A.nrows()):
            A[i, i] = A[i, i] - flint.arb(SHIFT)
        return ball_cholesky(A)[0] == "positive"


def mpmath_cholesky(parts, bits=256):
    """The Cholesky test in mpmath on the exact sum, rounded once to ``bits``, with Rump's
    bound at u = 2^-bits: proven when the shifted factorisation completes past that bound."""
    import mpmath
    n = parts[0].shape[0]
    u = 2.0 ** -bits
    with mpmath.workprec(bits + 4 * 53 + 64):
        exact = [[mpmath.fsum(mpmath.mpf(float(p[i, j])) for p in parts) for j in range(n)]
                 for i in range(n)]
    with mpmath.workprec(bits):
        M = mpmath.matrix(n, n)
        for i in range(n):
            for j in range(n):
                M[i, j] = +exact[i][j]
        absM = np.array([[abs(float(exact[i][j])) for j in range(n)] for i in range(n)])
        e = round_up(2 * u * np.linalg.norm(absM, "fro"))
        diag = np.array([float(M[i, i]) for i in range(n)])

        def try_shift(s):
            S = M.copy()
            for i in range(n):
                S[i, i] = S[i, i] - mpmath.mpf(s)
            try:
                mpmath.cholesky(S, tol=mpmath.mpf(0))
            except (ValueError, ZeroDivisionError):
                return None
            return np.array([float(S[i, i]) for i in range(n)])
        margin, _ = _cholesky_stage(diag, e, LAMBDA_MIN, try_shift, u)
        return margin is not None and margin > 0


def flint_eig(parts):
    import flint
    with flint.ctx.workprec(256):
        E = flint.acb_mat(_arb_sum(parts)).eig(multiple=True, nonstop=True)
        return all(e.real > SHIFT for e in E)


def flint_exact(parts, bits=90):
    import flint
    n = parts[0].shape[0]
    scale = 2 ** bits
    shift = math.ceil(Fraction(SHIFT) * scale)
    rows = [[math.floor(sum(Fraction(float(p[i, j])) for p in parts) * scale)
             - (shift + n if i == j else 0) for j in range(n)] for i in range(n)]
    P, _, _, U = flint.fmpz_mat(rows).fflu()
    return P.is_one() and all(U[k, k] > 0 for k in range(n))


METHODS = {"ball": ball, "mpmath": mpmath_cholesky, "flint_eig": flint_eig,
           "flint_exact": flint_exact}


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--sizes", default="40,80,160,320")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--others-max", type=int, default=160,
                    help="largest size given to the methods other than the ball stage")
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    rows = []
    with threadpool_limits(limits=1):
        for n in map(int, args.sizes.split(",")):
            parts = test_matrix(n)
            base = None
            for name, fn in METHODS.items():
                if name != "ball" and n > args.others_max:
                    continue
                sec, proven = median_seconds(lambda: fn(parts), args.repeat)
                base = base or sec
                rows.append({"size": n, "method": name, "seconds": sec,
                             "ratio_to_ball": sec / base, "proven": bool(proven)})
                print(f"n = {n:4d}  {name:12s} {sec:8.3f} s  x{sec / base:7.2f}  "
                      f"proven {proven}", flush=True)
    if args.json:
        write_rows(args.json, rows, lambda_min=LAMBDA_MIN, shift=SHIFT)


if __name__ == "__main__":
    main()
