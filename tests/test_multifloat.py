"""Multi-float arithmetic against exact rational arithmetic (fractions.Fraction)."""

from fractions import Fraction

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from ocp.multifloat import (mf_add, mf_matmul, mf_solve_refined, mf_sub_scaled, mf_to_float,
                            multifloat, two_prod, two_sum, unit_roundoff)

finite = st.floats(min_value=-1e200, max_value=1e200, allow_nan=False, allow_infinity=False)


@settings(max_examples=200, deadline=None)
@given(finite, finite)
def test_two_sum_is_error_free(a, b):
    s, e = two_sum(np.float64(a), np.float64(b))
    assert Fraction(float(s)) + Fraction(float(e)) == Fraction(a) + Fraction(b)


@settings(max_examples=200, deadline=None)
@given(st.floats(min_value=-1e150, max_value=1e150, allow_nan=False, allow_infinity=False),
       st.floats(min_value=-1e150, max_value=1e150, allow_nan=False, allow_infinity=False))
def test_two_prod_is_error_free(a, b):
    p, e = two_prod(np.float64(a), np.float64(b))
    if a == 0 or b == 0 or abs(a * b) > 1e-250:     # the error term underflows below that
        assert Fraction(float(p)) + Fraction(float(e)) == Fraction(a) * Fraction(b)


def test_mf_sub_scaled_is_exact():
    rng = np.random.default_rng(20261215)
    A, B = rng.normal(size=(4, 5)) * 1e9, rng.normal(size=(4, 5))
    c = float(rng.uniform(1e5, 1e6))
    W = mf_sub_scaled(A, c, B)
    for i in range(4):
        for j in range(5):
            assert sum(Fraction(float(w[i, j])) for w in W) == \
                Fraction(A[i, j]) - Fraction(c) * Fraction(B[i, j])


def _exact(M):
    return sum(Fraction(float(c)) for c in M)


def _exact_product(A, B):
    return [[sum(Fraction(A[i, k]) * Fraction(B[k, j]) for k in range(A.shape[1]))
             for j in range(B.shape[1])] for i in range(A.shape[0])]


def _wide_matrix(rng, shape):
    # entries spread over 40 orders of magnitude, mixed signs: cancellation everywhere
    return rng.standard_normal(shape) * 10.0 ** rng.integers(-20, 20, shape)


@pytest.mark.parametrize("terms", [2, 3])
@pytest.mark.parametrize("inner", [1, 7, 300])
def test_mf_matmul_matches_the_exact_product(rng, inner, terms):
    A, B = _wide_matrix(rng, (4, inner)), _wide_matrix(rng, (inner, 3))
    C = mf_matmul(A, B, terms)
    exact = _exact_product(A, B)
    # Ozaki's splitting is accurate relative to the row and column maxima (not |A| |B|)
    scale = inner * np.abs(A).max(axis=1)[:, None] * np.abs(B).max(axis=0)[None, :]
    for i in range(4):
        for j in range(3):
            err = abs(_exact([c[i, j] for c in C]) - exact[i][j])
            assert float(err) <= 8 * unit_roundoff(terms) * scale[i, j]
    # renormalised: each component below half an ulp of the one before
    for hi, lo in zip(C[:-1], C[1:]):
        assert np.all(np.abs(lo) <= np.spacing(np.abs(hi)) / 2)


@pytest.mark.parametrize("terms", [2, 3])
def test_blocked_accumulation_and_renormalisation_are_exact(rng, terms):
    """A product with more entries than a row block of the error-free sums (the path of the
    large verifier matrices): sampled entries against rational arithmetic, and the whole
    result against the same sums taken on whole arrays."""
    from ocp.multifloat import RENORMALISE_BLOCK, _renormalise_entries
    rows, inner = 3 * RENORMALISE_BLOCK // 150 + 7, 40
    A, B = _wide_matrix(rng, (rows, inner)), _wide_matrix(rng, (inner, 150))
    assert A.shape[0] * B.shape[1] > 2 * RENORMALISE_BLOCK
    C = mf_matmul(A, B, terms)
    scale = inner * np.abs(A).max(axis=1)[:, None] * np.abs(B).max(axis=0)[None, :]
    for i, j in zip(rng.integers(0, rows, 25), rng.integers(0, 150, 25)):
        exact = sum(Fraction(A[i, k]) * Fraction(B[k, j]) for k in range(inner))
        err = abs(_exact([c[i, j] for c in C]) - exact)
        assert float(err) <= 8 * unit_roundoff(terms) * scale[i, j]
    parts = [_wide_matrix(rng, (rows, 150)) for _ in range(5)]
    whole = _renormalise_entries(parts, terms)
    blocked = multifloat(tuple(parts), terms, renormalise=True)
    assert all(np.array_equal(x, y) for x, y in zip(whole, blocked))


@pytest.mark.parametrize("terms", [2, 3])
def test_mf_matmul_of_multifloat_operands(rng, terms):
    # operands with lower components: the product of the exact sums
    def operand(shape):
        parts = [rng.standard_normal(shape)]
        for _ in range(terms - 1):
            parts.append(parts[-1] * 2.0 ** -60 * rng.uniform(0.5, 1, shape))
        return tuple(parts)
    X, Y = operand((5, 6)), operand((6, 2))
    C = mf_matmul(X, Y, terms)
    for i in range(5):
        for j in range(2):
            ex = sum(_exact([c[i, k] for c in X]) * _exact([c[k, j] for c in Y]) for k in range(6))
            assert float(abs(_exact([c[i, j] for c in C]) - ex)) <= 8 * unit_roundoff(terms) * 6 * 16


def test_mf_add_is_exact_for_two_doubles():
    s = mf_add(np.array([1.0]), np.array([2.0 ** -80]))
    assert s[0][0] == 1.0 and s[1][0] == 2.0 ** -80
    t = mf_add(mf_add(np.array([1.0]), np.array([2.0 ** -70]), 3), np.array([2.0 ** -140]), 3)
    assert [float(c[0]) for c in t] == [1.0, 2.0 ** -70, 2.0 ** -140]


def _exact_solve(X, C):
    # Gauss-Jordan in rationals: the reference solution of X Y = C
    n = X.shape[0]
    M = [[Fraction(X[i, j]) for j in range(n)] + [Fraction(C[i, j]) for j in range(C.shape[1])]
         for i in range(n)]
    for k in range(n):
        p = next(i for i in range(k, n) if M[i][k] != 0)
        M[k], M[p] = M[p], M[k]
        piv = M[k][k]
        M[k] = [v / piv for v in M[k]]
        for i in range(n):
            if i != k and M[i][k] != 0:
                f = M[i][k]
                M[i] = [a - f * b for a, b in zip(M[i], M[k])]
    return np.array([[float(M[i][n + j]) for j in range(C.shape[1])] for i in range(n)])


def _hilbert(n):
    # rounded to double it is an exact rational matrix; cond ~5e18 at n = 13, ~1e26 at n = 18
    return 1.0 / (np.arange(n)[:, None] + np.arange(n)[None, :] + 1.0)


@pytest.mark.parametrize("n,terms,tol", [(13, 2, 1e-12), (18, 2, 1e-5), (18, 3, 1e-15)])
def test_refined_solve_beyond_one_over_eps(n, terms, tol):
    # double-precision solves return noise; the refined multi-float solve gives every column
    # to its own relative accuracy, ~cond * u
    X = _hilbert(n)
    C = np.eye(n)[:, :3] + np.eye(n)[:, -3:][:, ::-1] * 1e-3
    ref = _exact_solve(X, C)
    col_err = lambda Y: np.linalg.norm(Y - ref, axis=0) / np.linalg.norm(ref, axis=0)  # noqa: E731
    assert col_err(np.linalg.solve(X, C)).max() > 1e-2
    Y, hist = mf_solve_refined(X, C, terms=terms)
    assert col_err(mf_to_float(Y)).max() <= tol


@pytest.mark.parametrize("terms", [2, 3])
def test_products_split_by_zero_pattern_are_exact(rng, terms):
    """An operand with dense rows, dense columns and scattered nonzeros (the shape of W^(chi)
    in the split's coordinates) is multiplied by parts: the same floats as the dense product,
    and sampled entries against rational arithmetic."""
    import ocp.multifloat as mfm
    n = 96
    A = np.where(rng.random((n, n)) < 0.03, _wide_matrix(rng, (n, n)), 0.0)
    A[:8] = _wide_matrix(rng, (8, n))
    A[:, :6] = _wide_matrix(rng, (n, 6))
    B = _wide_matrix(rng, (n, 5 * n // 4))
    split = mfm._SplitOperand(A)
    assert split.work <= mfm.STRUCTURED_MAX_SHARE and len(split.ri) > 0
    for X, Y in ((A, B), (B.T, A.T)):
        C = mf_matmul(X, Y, terms)
        dense = mfm._structured_matmul
        try:
            mfm._structured_matmul = lambda _a, _b: np.matmul
            D = mf_matmul(X, Y, terms)
        finally:
            mfm._structured_matmul = dense
        assert all(np.array_equal(c, d) for c, d in zip(C, D))
        scale = n * np.abs(X).max(axis=1)[:, None] * np.abs(Y).max(axis=0)[None, :]
        for i, j in zip(rng.integers(0, X.shape[0], 6), rng.integers(0, Y.shape[1], 6)):
            exact = sum(Fraction(X[i, k]) * Fraction(Y[k, j]) for k in range(n))
            err = abs(_exact([c[i, j] for c in C]) - exact)
            assert float(err) <= 8 * unit_roundoff(terms) * scale[i, j]
