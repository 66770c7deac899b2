"""Benchmark: lmi.proofs.verify's verdicts against exact rational arithmetic and a plain double test.

Adversarial Lyapunov inequalities whose products cancel (:func:`skew_cancelling`), by the
size of the skew part, and symmetric matrices whose least eigenvalue lies below the Cholesky
test's level in double (:func:`ill_conditioned`): for each family, how often the plain test
in double (extreme eigenvalue against 50 n eps ||M||,
:func:`lmi.proofs.certificate.direct_definiteness`) is wrong, how often the verdict decides and at
which precision, and their median seconds. A verdict that is wrong would be a bug; the count
is reported, never tuned. BLAS on one thread.

    python -m benchmarks.verification [--cases 200] [--seed 20261215] [--json F]
"""

import argparse
import statistics
import time
from fractions import Fraction

import numpy as np
from threadpoolctl import threadpool_limits

from lmi.proofs.certificate import direct_definiteness
from lmi.proofs.verify import definite_verdict, lyapunov_verdict

from .common import write_rows

__all__ = ["skew_cancelling", "exact_lyapunov", "ill_conditioned", "exact_definite", "FAMILIES"]


def skew_cancelling(rng, big_decades=(4, 10)):
    """(W, X): X = diag(d), W = X^{-1} (K - eps I) with K skew of size ~big and eps near
    u big. In exact arithmetic X W + W^T X would be -2 eps I, but W's rounding moves it by
    ~u big, so its sign depends on bits that a test in double does not see."""
    n = int(rng.integers(3, 7))
    big = 10.0 ** rng.uniform(*big_decades)
    eps = big * 2.0 ** -53 * rng.uniform(0.1, 20)
    d = rng.uniform(0.5, 2.0, n)
    K = rng.normal(size=(n, n))
    K = (K - K.T) * big
    return np.diag(1 / d) @ (-eps * np.eye(n) + K), np.diag(d)


def exact_lyapunov(W, X, offset=None):
    """C - (X W + W^T X) > 0 for the floats W, X (an array, or a tuple of parts summed
    exactly) and the offset C (default 0), by exact Gaussian elimination on Fractions."""
    n = W.shape[0]
    parts = X if isinstance(X, tuple) else (X,)
    Wf = [[Fraction(float(v)) for v in row] for row in W]
    Xf = [[sum(Fraction(float(p[i, j])) for p in parts) for j in range(n)] for i in range(n)]
    C = np.zeros((n, n)) if offset is None else offset
    XW = [[sum(Xf[i][k] * Wf[k][j] for k in range(n)) for j in range(n)] for i in range(n)]
    A = [[Fraction(float(C[i, j])) - (XW[i][j] + XW[j][i]) for j in range(n)] for i in range(n)]
    return _eliminates_positive(A)


def exact_definite(A):
    """A > 0 for the float array A, by exact Gaussian elimination on Fractions."""
    return _eliminates_positive([[Fraction(float(v)) for v in row] for row in A])


def _eliminates_positive(M):
    """Whether Gaussian elimination of the symmetric Fraction matrix M (a list of rows,
    overwritten) meets only positive pivots, i.e. M > 0."""
    n = len(M)
    for k in range(n):
        if M[k][k] <= 0:
            return False
        for i in range(k + 1, n):
            f = M[i][k] / M[k][k]
            for j in range(k + 1, n):
                M[i][j] -= f * M[k][j]
    return True


def ill_conditioned(rng, decades=(15, 17)):
    """A = Q diag(lambda) Q^T, ||A|| ~ 1, with its least eigenvalue +-10^-d, d in ``decades``:
    below the Cholesky test's level in double (n u tr A), either sign."""
    n = int(rng.integers(8, 24))
    Q, _ = np.linalg.qr(rng.normal(size=(n, n)))
    lam = np.geomspace(1.0, 10.0 ** -rng.uniform(*decades), n)
    lam[-1] *= rng.choice([-1.0, 1.0])
    A = (Q * lam) @ Q.T
    return (A + A.T) / 2


def _skew_case(rng, decades):
    W, X = skew_cancelling(rng, decades)
    return (exact_lyapunov(W, X), lambda: direct_definiteness(X @ W + (X @ W).T, -1),
            lambda: lyapunov_verdict(W, X))


def _ill_case(rng, decades):
    A = ill_conditioned(rng, decades)
    return exact_definite(A), lambda: direct_definiteness(A, 1), lambda: definite_verdict(A)


def _family(rng, name, case, decades, cases):
    """One row: ``cases`` draws of ``case(rng, decades) -> (truth, plain, verdict)``."""
    row = {"family": name, "decades": list(decades), "cases": cases, "truth_definite": 0,
           "plain_wrong": 0, "verdict_wrong": 0, "verdict_true": 0, "verdict_false": 0,
           "undecided": 0, "precision": {}}
    t_plain, t_verdict = [], []
    for _ in range(cases):
        truth, plain_test, verdict = case(rng, decades)
        t0 = time.perf_counter()
        plain = plain_test()
        t_plain.append(time.perf_counter() - t0)
        t0 = time.perf_counter()
        v = verdict()
        t_verdict.append(time.perf_counter() - t0)
        row["truth_definite"] += int(truth)
        says = bool(plain.margin > plain.level)
        row["plain_wrong"] += int(says != truth)
        row["verdict_wrong"] += int(v.holds is not None and v.holds != truth)
        row["verdict_true"] += int(v.holds is True)
        row["verdict_false"] += int(v.holds is False)
        row["undecided"] += int(v.holds is None)
        if v.holds is not None:
            row["precision"][v.precision] = row["precision"].get(v.precision, 0) + 1
    row["plain_seconds"] = statistics.median(t_plain)
    row["verdict_seconds"] = statistics.median(t_verdict)
    row["ratio"] = row["verdict_seconds"] / row["plain_seconds"]
    return row


#: (family, case, decades): the Lyapunov inequalities whose products cancel, by the size of
#: the skew part, then symmetric matrices whose least eigenvalue is below double's level.
FAMILIES = tuple(("skew", _skew_case, d) for d in ((2, 4), (4, 7), (7, 10), (10, 13))) + (
    ("ill-conditioned", _ill_case, (15, 17)),)


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cases", type=int, default=200)
    ap.add_argument("--seed", type=int, default=20261215)
    ap.add_argument("--json")
    args = ap.parse_args()
    rng = np.random.default_rng(args.seed)
    rows = []
    with threadpool_limits(limits=1):
        for name, case, decades in FAMILIES:
            cases = args.cases if name == "skew" else max(args.cases // 4, 1)
            r = _family(rng, name, case, decades, cases)
            rows.append(r)
            print(f"{name} 1e{decades[0]}..1e{decades[1]}: {r['cases']} cases, "
                  f"{r['truth_definite']} definite; plain double wrong {r['plain_wrong']}, "
                  f"verdict wrong {r['verdict_wrong']}, undecided {r['undecided']}, "
                  f"precisions {r['precision']}; verdict {r['verdict_seconds'] * 1e3:.2f} ms "
                  f"= {r['ratio']:.1f}x the plain test", flush=True)
    if args.json:
        write_rows(args.json, rows)


if __name__ == "__main__":
    main()
