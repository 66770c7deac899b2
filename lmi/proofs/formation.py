"""W^(chi) of eq. (26) formed from the design's floats, with a bound on every rounding.

The design's data are the floats Abar, F_j, C_j, K (the coupling of eq. 16), T_j and L_1.
Every proof about W^(chi) = blkdiag(Abar - F_j C_j) + K - chi blkdiag(T_j^{-1}) (L_1 (x) I)
is about the exact matrix of those floats: W_0 is formed error-free as a three-term
multi-float up to the splitting bound (:func:`drift_rounding`), each T_j^{-1} is formed in
triple-double with a bound (:func:`inverse_dd`), and the coupling's products are formed
error-free up to the splitting bound (:func:`w_parts`).
"""

from typing import NamedTuple

import numpy as np
import scipy.linalg as sla

from ocp.multifloat import mf_add, mf_matmul, mf_neg, mf_renormalise, mf_to_float, two_prod
from ocp.observer import error_matrix
from ocp.rounding import MULTIFLOAT_REL, UNDERFLOW_BOUND, UNIT_ROUNDOFF as U

from .by_blocks import bounded_product, times_abs

__all__ = ["CouplingData", "drift_rounding", "inverse_dd", "coupling_parts", "w_parts",
           "ABOUT"]

#: What every certificate of W^(chi) is about (results.json ``chi.certificate.*.about``).
ABOUT = ("the exact W(chi) = blkdiag(Abar - F_j C_j) + K - chi blkdiag(T_j^-1) (L_1 (x) I) of "
         "the design's floats Abar, F_j, C_j, K, L_1 and the point's chi and T_j: the "
         "rounding of W_0, of the inverses and of the products bounded")


class CouplingData(NamedTuple):
    """The data of W^(chi) = W_0 - chi blkdiag(T_j^{-1}) (L_1 (x) I): W_0 as formed in double
    (for the candidates' construction), W_0 as a three-term multi-float within the entrywise
    W0_error of the design's (for the proofs), each T_j^{-1} as a triple-double R_j within
    the entrywise bound D_j of the exact inverse of the float T_j, and L_1."""

    W0: np.ndarray
    W0_parts: tuple
    W0_error: np.ndarray
    inverses: list
    L1: np.ndarray


def drift_rounding(problem, design):
    """(W_0, parts, E_0): W_0 = blkdiag(fl(Abar - fl(F_j C_j))) + K as
    :func:`ocp.observer.error_matrix` forms it at chi = 0; the exact blkdiag(Abar - F_j C_j)
    + K of the floats as a three-term multi-float ``parts``, each F_j C_j an error-free
    product; and an entrywise bound E_0 on the distance of the parts' sum to it (the
    products' splitting bound, the renormalisation's, and what underflow adds).

    Parameters
    ----------
    problem : PatternProblem
    design : ObserverDesign

    Returns
    -------
    W0 : ndarray
        W_0 in double, mN x mN.
    parts : tuple of ndarray
        The three components of the exact W_0 of the floats.
    E0 : ndarray
        The entrywise bound.
    """
    W0 = error_matrix(problem, design, 0.0)
    N, m = problem.N, problem.m
    E = np.zeros_like(W0)
    # the k-th components of every -F_j C_j share one array: their blocks do not overlap,
    # so the terms hold the same floats as one array per leader and component would, in
    # 5 arrays of order mN instead of 2 + 3m
    products = [np.zeros_like(W0) for _ in range(3)]
    for j, (Fj, Cj) in enumerate(zip(design.F_list, design.C_list)):
        Fj, Cj = np.atleast_2d(Fj), np.atleast_2d(Cj)
        blk = slice(j * N, (j + 1) * N)
        for t, p in zip(products, mf_matmul(Fj, Cj, 3)):
            t[blk, blk] = -p
        E[blk, blk] = (MULTIFLOAT_REL * Fj.shape[1] * np.abs(Fj).max(axis=1, keepdims=True)
                       * np.abs(Cj).max(axis=0, keepdims=True))
    terms = [sla.block_diag(*[problem.Abar] * m), design.K_coupling, *products]
    parts = mf_renormalise(terms, 3)
    mag = sum(np.abs(t) for t in terms)
    E = (E + 4 * MULTIFLOAT_REL * mag + UNDERFLOW_BOUND) * (1 + 8 * U)
    return W0, parts, E


def inverse_dd(T, steps=2):
    """(R, D): T^{-1} as a three-term multi-float R (fl(T^{-1}) and ``steps`` Newton steps
    R + E R with E = I - R T formed error-free, each squaring the relative error, to about
    (eps kappa(T))^3 after two) and an entrywise bound D >= |T^{-1} - R| (inf where the
    residual below is not small enough to give one).

    With E_2 = I - R T, T^{-1} - R = E_2 T^{-1} = E_2 R + E_2 (T^{-1} - R). For any
    entrywise bound e >= |E_2| with q = ||e||_inf < 1, column j of D_0 = e |R| bounds
    that of |T^{-1} - R| up to e 1 ||D_0[:, j]||_inf / (1 - q), so

        |T^{-1} - R| <= D_0 + (e 1) max_i D_0[i, :] / (1 - q).

    E_2 is formed in three-term multi-float: e is its double part's magnitude, the
    product's truncation (:func:`lmi.proofs.by_blocks.bounded_product`, by the rows of |R|
    and the columns of |T|) and the rounding to double. Entry by entry, the floor of that
    truncation weighs each entry by its own row and column of R rather than by
    ||R||_F, which for an ill-conditioned T is orders of magnitude tighter than a 2-norm
    bound put in every entry."""
    n = T.shape[0]
    R = (np.linalg.inv(T),)
    for _ in range(steps):
        E = mf_to_float(mf_add(np.eye(n), mf_neg(mf_matmul(R, T, 3)), 3))
        R = mf_add(R, mf_matmul(E, R, 3), 3)
    RT, trunc = bounded_product(R, T)
    E2 = mf_to_float(mf_add(np.eye(n), mf_neg(RT), 3))
    # the difference's renormalisation (below 2^-130 of its inputs per entry), then the
    # rounding of its three terms to double
    e = (np.abs(E2) * (1 + 4 * U) + trunc + MULTIFLOAT_REL * (np.eye(n) + np.abs(RT[0]))
         + UNDERFLOW_BOUND) * (1 + 8 * U)
    q = float(e.sum(axis=1).max()) * (1 + (n + 8) * U)
    if not q < 0.5:
        return R, np.full((n, n), np.inf)
    D0 = times_abs(e, sum(np.abs(p) for p in R) * (1 + 4 * U))
    D = (D0 + np.outer(e.sum(axis=1), D0.max(axis=0)) / (1 - q) * (1 + (n + 8) * U)) \
        * (1 + 8 * U)
    return R, D


def coupling_parts(problem, design, T_list=None):
    """The :class:`CouplingData` of W^(chi) for these T_j (default: the paper's T)."""
    m = problem.m
    Ts = [design.T] * m if T_list is None else list(T_list)
    # the paper's design repeats one T for every leader: each distinct array is inverted once
    inverses = {}
    for T in Ts:
        if id(T) not in inverses:
            inverses[id(T)] = inverse_dd(T)
    return CouplingData(*drift_rounding(problem, design), [inverses[id(T)] for T in Ts],
                        design.L1)


def w_parts(data, chi):
    """(W, E): W^(chi) of the exact data as a three-term multi-float W and an entrywise bound
    E on its distance to the exact W^(chi) (W_0's rounding, the inverses, underflow and the
    renormalisation).

    chi L_1 is formed exactly as a double-double (:func:`ocp.multifloat.two_prod`). Block
    (j, k) of chi blkdiag(T_j^{-1}) (L_1 (x) I) is the scalar (chi L_1)[j, k] times R_j, so
    every product of a component of the one with a component of the other is an error-free
    :func:`two_prod`, and W is their sum with W_0's parts, renormalised once.

    Parameters
    ----------
    data : CouplingData
        From :func:`coupling_parts`.
    chi : float
        The coupling gain.

    Returns
    -------
    W : tuple of ndarray
        The three components.
    E : ndarray
        The entrywise bound.
    """
    W0, W0p, W0_error, inv, L1 = data
    m = L1.shape[0]
    N = W0.shape[0] // m
    cl = two_prod(float(chi), L1)
    # each scalar repeated over its block, each R_j over its block row
    C = [np.repeat(np.repeat(c, N, axis=0), N, axis=1) for c in cl]
    R = [np.vstack([np.tile(Rj[b], (1, m)) for Rj, _ in inv]) for b in range(3)]
    terms = list(W0p)
    for c in C:
        for Rb in R:
            terms.extend(-t for t in two_prod(c, Rb))
    W = mf_renormalise(terms, 3)
    # block (j, k) of the inverses' distance: D_j, weighed by |chi L_1[j, k]| through C[0]
    r = np.vstack([np.tile(Dj, (1, m)) for _, Dj in inv])
    bound = (r * np.abs(C[0]) * (1 + 4 * U) + W0_error
             + 4 * MULTIFLOAT_REL * sum(np.abs(t) for t in terms) + UNDERFLOW_BOUND) * (1 + 8 * U)
    return W, bound
