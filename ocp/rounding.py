"""The rounding rules of patternbench, each defined once.

Every module that decides a sign, a rank or a proof from floating-point numbers takes its
rule from here:

=================================  ==============================================================
:data:`UNIT_ROUNDOFF`              u = 2^-53, the unit roundoff of IEEE double precision
:func:`gamma`                      gamma_k = k u / (1 - k u), the bound of a k-term sum or dot
                                   product (Higham, *Accuracy and Stability*, Lemma 3.1)
:func:`round_up`                   a computed bound enlarged past its own few roundings
:data:`MULTIFLOAT_REL`             the three-term products' error, relative to
                                   n max|a_i| max|b_j| (:mod:`lmi.proofs.verify`)
:func:`rounding_level`             50 n eps scale: the norm-wise level below which an eigenvalue
                                   or margin has no sign
:func:`eigenvalue_rounding_level`  that level for the eigenvalues of one matrix
:func:`pivot_floor`                1e3 n eps scale: the smallest pivot a factorisation accepts
                                   before it calls the matrix singular
:data:`PSD_RTOL`                   a symmetric matrix is PSD when lambda_min >= -PSD_RTOL ||P||
:data:`ZERO_RTOL`                  an eigenvalue is zero within ZERO_RTOL times its matrix's norm
:data:`ETA`                        2^-1074, the smallest positive (subnormal) double
:data:`UNDERFLOW_BOUND`            what gradual underflow can add, in absolute terms, to a
                                   quantity the proofs form from entries in their safe range
:func:`power_of_two_scaling`       the exponent k that brings an array into that range exactly
=================================  ==============================================================

The tolerances of the methods (residual targets, iteration caps) are
:mod:`ocp.settings`' instead.
"""

import numpy as np

from .settings import DEFAULTS

__all__ = ["UNIT_ROUNDOFF", "EPS", "MULTIFLOAT_REL", "gamma", "round_up", "ROUNDING_FACTOR",
           "rounding_level", "eigenvalue_rounding_level", "PIVOT_FACTOR", "pivot_floor",
           "PSD_RTOL", "ZERO_RTOL", "ETA", "UNDERFLOW_BOUND", "SAFE_EXPONENT",
           "power_of_two_scaling", "scale_exactly"]

#: u, the unit roundoff of double precision: fl(x op y) = (x op y)(1 + d), |d| <= u.
UNIT_ROUNDOFF = 2.0 ** -53
#: The machine epsilon, 2u: the spacing of doubles at 1.
EPS = float(np.finfo(float).eps)
#: The error bound of a three-term product (:mod:`lmi.proofs.verify`), relative to
#: n max|a_i| max|b_j| per entry: far above the splitting's own 2^-150 (Ozaki, Ogita,
#: Oishi, Rump 2012), so the constants of that analysis need not be tracked.
MULTIFLOAT_REL = 2.0 ** -130
#: The factor of the norm-wise rounding rule (:func:`rounding_level`).
ROUNDING_FACTOR = 50
#: The factor of the pivot rule (:func:`pivot_floor`).
PIVOT_FACTOR = 1e3
#: The PSD test: lambda_min(P) >= -PSD_RTOL ||P||_2 (a Riccati solution's rounding).
PSD_RTOL = 1e-10
#: Zero modes lie within this fraction of their matrix's norm (:mod:`ocp.closed_loop`).
ZERO_RTOL = DEFAULTS.zero_mode_rtol
#: The smallest positive double, 2^-1074: the spacing of the subnormal numbers.
ETA = 2.0 ** -1074
#: An absolute bound on what gradual underflow adds to one entry formed by the proofs from
#: entries of magnitude below 2^SAFE_EXPONENT: each operation whose result underflows adds
#: at most ETA / 2, and 2^70 operations per entry stay below 2^-1004. It is far below any
#: margin that double-double can resolve at that scale.
UNDERFLOW_BOUND = 2.0 ** -1000
#: The proofs' safe range: entries of magnitude below 2^SAFE_EXPONENT and above its inverse.
#: Their products and sums of up to 2^100 terms stay finite, Dekker's splitting constant
#: (2^27 + 1) x stays below the overflow threshold, and a product of two such entries is
#: either normal or below UNDERFLOW_BOUND's concern.
SAFE_EXPONENT = 400


def gamma(k, u=UNIT_ROUNDOFF):
    """gamma_k = k u / (1 - k u): the relative error bound of a sum of k terms.

    Higham, *Accuracy and Stability of Numerical Algorithms*, 2nd ed., Lemma 3.1.

    >>> gamma(1) > 2.0 ** -53
    True
    """
    return k * u / (1 - k * u)


def round_up(x, k=8):
    """x enlarged past the rounding of the k or fewer operations that computed it.

    The term 1e-300 keeps a bound that rounded to zero positive.
    """
    return float(x) * (1 + k * UNIT_ROUNDOFF) + 1e-300


def rounding_level(n, scale):
    """50 n eps scale: the norm-wise rounding level of an order-n computation on data of size
    ``scale`` (an eigenvalue decomposition, or a matrix formed by sums of n products).

    A backward-stable eigensolver returns the eigenvalues of a matrix within about
    n eps ||A|| of A; the factor 50 covers the constants of the error bounds. An eigenvalue
    (or margin) of smaller magnitude has no sign. :func:`ocp.linalg.eigenvalue_level` is the
    sharper rule for one simple eigenvalue.

    Parameters
    ----------
    n : int
        The order of the computation.
    scale : float
        The size of its data (a norm).

    Returns
    -------
    float
        The level.

    Examples
    --------
    >>> rounding_level(10, 2.0) == 50 * 10 * 2.0 ** -52 * 2.0
    True
    """
    return ROUNDING_FACTOR * n * EPS * float(scale)


def eigenvalue_rounding_level(A):
    """:func:`rounding_level` of the eigenvalues of A, with ||A||_1 as its scale."""
    return rounding_level(A.shape[0], np.linalg.norm(A, 1))


def pivot_floor(n, scale):
    """1e3 n eps scale: the smallest pivot (or eigenvalue of a factor) of an order-n matrix
    of size ``scale`` that a factorisation treats as nonzero.

    It is looser than :func:`rounding_level` on purpose. A pivot just above the rounding
    level is decided, but inverting it amplifies the rounding by its reciprocal: the routes
    that take it (a dual Riccati solution's inverse, a stage-constraint elimination) refuse
    it and fall back to a better-conditioned method.
    """
    return PIVOT_FACTOR * n * EPS * float(scale)


def power_of_two_scaling(*arrays):
    """The exponent k such that 2^k times the largest magnitude among ``arrays`` lies in
    [1, 2), or 0 where that magnitude already lies in the safe range
    [2^-SAFE_EXPONENT, 2^SAFE_EXPONENT] (or every entry is zero).

    Scaling by 2^k is exact except where an entry falls below the normal range; see
    :func:`scale_exactly`.

    >>> power_of_two_scaling(np.array([1e-160])), power_of_two_scaling(np.array([3.0]))
    (532, 0)
    """
    top = max((float(np.max(np.abs(a))) if np.size(a) else 0.0) for a in arrays)
    if top == 0.0 or not np.isfinite(top) or 2.0 ** -SAFE_EXPONENT <= top <= 2.0 ** SAFE_EXPONENT:
        return 0
    return -int(np.frexp(top)[1]) + 1


def scale_exactly(a, k):
    """(2^k a, exact): the array scaled by a power of two, and whether no entry lost a bit
    (an entry that falls into the subnormal range may; one that overflows is inf)."""
    a = np.asarray(a, dtype=float)
    if k == 0:
        return a, True
    s = np.ldexp(a, k)
    return s, bool(np.all(np.isfinite(s)) and np.array_equal(np.ldexp(s, -k), a))
