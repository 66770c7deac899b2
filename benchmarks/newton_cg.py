"""Benchmark: conjugate gradients on the per-leader co-design's Newton systems, in iterations.

The per-leader co-design's Newton (Schur-complement) system has 1 + m N (N + 1) / 2
variables; at 7 x 7 it does not fit. Solving it without forming it means a Krylov method
inside the primal-dual method. This benchmark measures what that would cost where the
system still fits: it follows the primal-dual path of
:func:`lmi.interior.codesign_barrier.codesign_barrier` and, at each of its Newton systems,
counts the preconditioned conjugate-gradient iterations (scipy.sparse.linalg.cg) to a
relative residual of ``--rtol`` for one seeded right-hand side, with

- ``jacobi``: the system's diagonal;
- ``block_jacobi``: its exact diagonal blocks by leader (chi's entry apart), each factorised
  by Cholesky: the candidate preconditioner that costs m Cholesky factors of order
  N (N + 1) / 2 per Newton system (None where rounding leaves a block indefinite);
- ``low_rank``: the part of the system that the LMI's r largest scaling directions carry,
  kept whole, and the diagonal blocks by leader of the rest (:func:`_low_rank_split`). The
  Nesterov-Todd scaling D of the LMI splits into D_1 (its r largest eigenpairs) and the rest;
  A^T(D_1 A(.) D_1) has rank at most r (r + 1) / 2, so a solver applies this preconditioner
  by the Woodbury identity at that order. Here r is the number of D's eigenvalues above the
  geometric mean of its extreme ones, at most N: the capacitance is then no larger than one
  leader's block. The benchmark factorises the preconditioner whole (the count is the
  same).

The ill-conditioning of an interior point's Schur complement comes from D's two clusters of
eigenvalues, near mu^(-1/2) and mu^(1/2), and the low-rank term holds the first one's square
(Zhang and Lavaei, Math. Program. 2021; Habibi, Kocvara and Stingl, Loraine, Optim. Methods
Softw. 2023).

A count of ``--maxiter`` + 1 means the residual was not reached.

Iteration counts do not depend on the machine or its load. The path is the one the run
follows (the same start, steps and stopping rule).

    python -m benchmarks.newton_cg [--scenarios paper_3x3] [--rtol 1e-8] [--json out.json]
"""

import argparse

import numpy as np
import scipy.linalg as sla
from scipy.sparse.linalg import LinearOperator, cg
from threadpoolctl import threadpool_limits

from lmi.interior.codesign_barrier import (MAX_PRIMAL_DUAL_ITERATIONS, PRIMAL_DUAL_TOL,
                                           BarrierProblem)
from lmi.interior.primal_dual import primal_dual_path
from ocp import minimal_psd_riccati
from ocp.observer import design_observer
from scenarios import load_scenario

from .common import write_rows

#: The seed of the right-hand side every preconditioner is measured on.
RHS_SEED = 0


class _Recording:
    """A co-design problem whose Newton systems are kept as they are assembled."""

    def __init__(self, bp):
        self._bp, self.systems = bp, []

    def __getattr__(self, name):
        return getattr(self._bp, name)

    def hessian(self, Ds):
        H = self._bp.hessian(Ds)
        self.systems.append((H, Ds))
        return H


def _pcg_iterations(H, precondition, rtol, maxiter):
    """CG iterations on H y = b (b seeded) to ``rtol``, or ``maxiter`` + 1 where not reached."""
    b = np.random.default_rng(RHS_SEED).normal(size=H.shape[0])
    count = [0]

    def step(_y):
        count[0] += 1
    op = LinearOperator(H.shape, matvec=lambda v: H @ v)
    M = LinearOperator(H.shape, matvec=precondition)
    _, info = cg(op, b, rtol=rtol, atol=0.0, maxiter=maxiter, M=M, callback=step)
    return count[0] if info == 0 else maxiter + 1


def _block_jacobi(H, m, p):
    """The inverse of H's diagonal blocks: chi's entry, then one block of order p per leader."""
    factors = [sla.cho_factor(H[1 + j * p:1 + (j + 1) * p, 1 + j * p:1 + (j + 1) * p])
               for j in range(m)]

    def apply(r):
        z = np.empty_like(r)
        z[0] = r[0] / H[0, 0]
        for j, f in enumerate(factors):
            z[1 + j * p:1 + (j + 1) * p] = sla.cho_solve(f, r[1 + j * p:1 + (j + 1) * p])
        return z
    return apply


def _low_rank_split(bp, Ds):
    """(H_1, r): the LMI's part A^T(D_1 A(.) D_1) of the Newton system, D_1 the r largest
    eigenpairs of the LMI's scaling D = Ds[0], r the count above the geometric mean of D's
    extreme eigenvalues, at most N."""
    w, V = np.linalg.eigh(Ds[0])
    r = min(int(np.sum(w >= np.sqrt(w[-1] * max(w[0], np.finfo(float).tiny)))), bp.N)
    D1 = (V[:, -r:] * w[-r:]) @ V[:, -r:].T if r else np.zeros_like(Ds[0])
    return bp.hessian([D1] + [np.zeros_like(D) for D in Ds[1:]]), r


def _low_rank_iterations(H, bp, Ds, rtol, maxiter):
    """(CG iterations with the low-rank preconditioner, r), the count None where rounding
    leaves the rest's diagonal blocks or the preconditioner numerically indefinite."""
    H1, r = _low_rank_split(bp, Ds)
    E, P = H - H1, H1.copy()
    P[0, 0] += E[0, 0]
    for j in range(bp.m):
        sl = slice(1 + j * bp.p, 1 + (j + 1) * bp.p)
        P[sl, sl] += E[sl, sl]
    try:
        for j in range(bp.m):
            sl = slice(1 + j * bp.p, 1 + (j + 1) * bp.p)
            sla.cho_factor(E[sl, sl])
        f = sla.cho_factor(P)
    except np.linalg.LinAlgError:
        return None, r
    return _pcg_iterations(H, lambda v: sla.cho_solve(f, v), rtol, maxiter), r


def _block_jacobi_iterations(H, bp, rtol, maxiter):
    """CG iterations with the block-Jacobi preconditioner, or None where rounding leaves a
    diagonal block numerically indefinite (the last Newton systems of a path)."""
    try:
        apply = _block_jacobi(H, bp.m, bp.p)
    except np.linalg.LinAlgError:
        return None
    return _pcg_iterations(H, apply, rtol, maxiter)


def measure(name, rtol, maxiter):
    """The rows of one scenario: one per Newton system of its per-leader primal-dual path."""
    pr = load_scenario(name).problem
    des = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    with threadpool_limits(limits=1):
        bp = BarrierProblem(pr, des, True, False, 1e-7)
        x = bp.feasible_start()
        bp.tau = bp.tau_z = 1e4 * float(np.trace(x[1][0]))
        rec = _Recording(bp)
        _, _, status, info = primal_dual_path(rec, x, bp.dual_start(x), tol=PRIMAL_DUAL_TOL,
                                              max_iterations=MAX_PRIMAL_DUAL_ITERATIONS)
        rows = []
        for k, (H, Ds) in enumerate(rec.systems):
            mu, obj = info["trace"][k][0], info["trace"][k][1]
            w = np.linalg.eigvalsh(H)
            rows.append({
                "scenario": name, "variables": int(H.shape[0]), "iteration": k,
                "relative_gap": mu * sum(S.shape[0] for S in bp.slacks(x)) / obj,
                "condition": float(w[-1] / w[0]) if w[0] > 0 else None,
                "jacobi": _pcg_iterations(H, lambda r, d=np.diag(H).copy(): r / d, rtol,
                                          maxiter),
                "block_jacobi": _block_jacobi_iterations(H, bp, rtol, maxiter),
                **dict(zip(("low_rank", "low_rank_r"),
                           _low_rank_iterations(H, bp, Ds, rtol, maxiter))),
                "path_status": status})
    return rows


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--scenarios", default="paper_3x3")
    ap.add_argument("--rtol", type=float, default=1e-8)
    ap.add_argument("--maxiter", type=int, default=3000)
    ap.add_argument("--json", help="write the rows to this file")
    args = ap.parse_args()
    rows = []
    for name in args.scenarios.split(","):
        for r in measure(name, args.rtol, args.maxiter):
            rows.append(r)
            print(f"{name:10s} iteration {r['iteration']:3d}  gap {r['relative_gap']:.1e}  "
                  f"condition {r['condition'] or float('nan'):.1e}  jacobi {r['jacobi']:5d}  "
                  f"block-jacobi {r['block_jacobi']}  low-rank {r['low_rank']} "
                  f"(r = {r['low_rank_r']})", flush=True)
    if args.json:
        write_rows(args.json, rows, rtol=args.rtol, maxiter=args.maxiter)


if __name__ == "__main__":
    main()
