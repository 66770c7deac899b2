"""lmi.proofs.verify against exact rational arithmetic: a verdict is never wrong, and it decides
where a plain double test is fooled."""

import numpy as np
import pytest

from benchmarks.verification import (exact_definite, exact_lyapunov, ill_conditioned,
                                     skew_cancelling)
from lmi.proofs.certificate import consensus_basis_factor, direct_definiteness
from lmi.proofs.verify import definite_verdict, lyapunov_verdict
from ocp.errors import InputError


def test_verdicts_agree_with_exact_arithmetic_where_a_double_test_is_fooled():
    rng = np.random.default_rng(20261215)
    fooled = decided = 0
    for _ in range(200):
        W, X = skew_cancelling(rng)
        truth = exact_lyapunov(W, X)
        P = X @ W
        plain = direct_definiteness(P + P.T, -1)
        v = lyapunov_verdict(W, X)
        assert v.holds is None or v.holds == truth
        if v.holds is True:
            assert v.margin > 0 and v.level > 0
        decided += v.holds is not None
        if plain.margin > plain.level and not truth:
            fooled += 1
            assert v.holds is not True
    assert fooled >= 1, "the construction should fool the plain test at least once"
    assert decided >= 190


def test_definite_verdict_escalates_beyond_double_for_an_ill_conditioned_matrix():
    u = 2.0 ** -52
    pd = definite_verdict(np.array([[1.0, 1.0], [1.0, 1.0 + u]]))      # det = u > 0
    assert pd.holds is True and pd.precision in ("double-double congruence", "arb-512")
    assert 0 < pd.margin < u
    indefinite = definite_verdict(np.array([[1.0, 1.0], [1.0, 1.0 - u]]))   # det = -u
    assert indefinite.holds is False and indefinite.margin < 0
    singular = definite_verdict(np.array([[1.0, 1.0], [1.0, 1.0]]))
    assert singular.holds is None


def test_a_formation_error_is_part_of_the_proof():
    A = np.diag([1.0, 2.0])
    assert definite_verdict(A, formation_error=0.5).holds is True
    assert definite_verdict(A, formation_error=1.5, escalate=False).holds is None


def test_an_unstable_w_is_never_certified():
    W = np.array([[0.1, 1.0], [0.0, -1.0]])    # an eigenvalue at +0.1
    for X in (np.eye(2), np.diag([1.0, 7.0]), np.array([[2.0, 0.3], [0.3, 1.0]])):
        assert lyapunov_verdict(W, X).holds is not True


def test_bad_input_names_what_was_expected():
    with pytest.raises(InputError, match="symmetric"):
        lyapunov_verdict(np.eye(2), np.array([[1.0, 2.0], [0.0, 1.0]]))
    with pytest.raises(InputError, match="square"):
        lyapunov_verdict(np.eye(2), np.eye(3))


def test_rung_proofs_on_paper_3x3_prove_stable_and_never_unstable_points():
    from lmi.proofs.certificate import rung_proof
    from lmi.closed_form import closed_form_fixed_T
    from ocp.observer import design_observer, error_matrix
    from ocp.riccati import minimal_psd_riccati
    from scenarios import load_scenario
    pr = load_scenario("paper_3x3").problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    des = design_observer(pr, ric.P)
    chi = 1.01 * closed_form_fixed_T(des, pr.N)[0]
    v, matrix = rung_proof(pr, des, chi)
    assert v.holds is True and matrix.startswith("blkdiag(T_j)") and v.margin > 0
    for chi in (0.0, 10.0, 30.0):
        # numpy's eigenvalues, a route apart from the verdict's, say W(chi) is unstable
        assert np.linalg.eigvals(error_matrix(pr, des, chi)).real.max() > 1e-6
        assert rung_proof(pr, des, chi)[0].holds is not True
    # the common-T co-design's own Lyapunov matrix, with its consensus term Y
    from lmi.ladder.codesign import codesign
    r = codesign(pr, des, per_leader=False, solver="barrier")
    v, matrix = rung_proof(pr, des, r.chi, r.T_list, r.Y)
    assert r.Y is not None and v.holds is True and "Y" in matrix
    assert np.linalg.eigvals(error_matrix(pr, des, r.chi, r.T_list)).real.max() < 0


def _consensus_case(rng, m=3, N=2):
    """(W0, X, L1, chi): X = I, L1 a path, and W0 whose consensus block of
    -(X W0 + W0^T X) (its block sum) is diag(1, +-delta) up to rounding: for large chi the
    inequality's sign rests on delta, which is far below chi u."""
    L1 = np.diag(np.r_[1.0, 2 * np.ones(m - 2), 1.0]) - np.eye(m, k=1) - np.eye(m, k=-1)
    W0 = rng.normal(size=(m * N, m * N))
    G = sum((W0 + W0.T)[j * N:(j + 1) * N, k * N:(k + 1) * N] for j in range(m) for k in range(m))
    delta = rng.choice([-1.0, 1.0]) * 10.0 ** rng.uniform(-15, -5)
    W0[:N, :N] -= (G + np.diag([1.0, delta])) / 2
    return W0, np.eye(m * N), L1, 10.0 ** rng.uniform(9, 14)


def _exact_consensus(W0, X, L1, chi):
    """2 chi (L1 (x) I) - (X W0 + W0^T X) > 0 for the floats given, by Fractions (2 chi times
    the Laplacian's entries 1, 2 and -1 is exact in floating point)."""
    N = W0.shape[0] // L1.shape[0]
    return exact_lyapunov(W0, X, offset=(2.0 * chi) * np.kron(L1, np.eye(N)))


def test_the_consensus_basis_decides_what_the_original_one_cannot_and_is_never_wrong():
    rng = np.random.default_rng(20261216)
    decided = only_in_basis = 0
    for _ in range(60):
        W0, X, L1, chi = _consensus_case(rng)
        truth = _exact_consensus(W0, X, L1, chi)
        Sm, LS = consensus_basis_factor(L1)
        N = W0.shape[0] // L1.shape[0]
        C = np.kron((2.0 * chi) * LS, np.eye(N))
        v = lyapunov_verdict(W0, X, offset=C, offset_error=np.abs(C) * 2.0 ** -52, basis=Sm)
        assert v.holds in (True, None) and (v.holds is None or truth)
        plain = lyapunov_verdict(W0, X, offset=(2.0 * chi) * np.kron(L1, np.eye(N)),
                                 offset_error=2.0 ** -52 * 4 * chi * 4 * N, escalate=False)
        assert plain.holds is None or plain.holds == truth
        decided += v.holds is True
        only_in_basis += v.holds is True and plain.holds is None
    assert decided >= 15 and only_in_basis >= 10


def test_consensus_basis_factor_is_exact_or_refused():
    L1 = np.array([[1.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
    Sm, LS = consensus_basis_factor(L1)
    assert np.array_equal(LS[0], np.zeros(3)) and np.array_equal(LS[1:, 1:], L1[1:, 1:])
    assert consensus_basis_factor(L1 * 0.3) is None          # not an integer Laplacian
    with pytest.raises(InputError, match="unit lower-triangular"):
        lyapunov_verdict(np.eye(6), np.eye(6), basis=np.ones((3, 3)))


def test_a_lyapunov_matrix_given_as_an_exact_sum_of_parts_is_never_misjudged():
    # X = I + 1 1^T (x) Y with Y's entries far below X's ulp in places: fl(I + Y) would round
    rng = np.random.default_rng(20261217)
    decided = 0
    for _ in range(40):
        W0, X, L1, chi = _consensus_case(rng)
        N, m = W0.shape[0] // L1.shape[0], L1.shape[0]
        Y = rng.normal(size=(N, N)) * 10.0 ** rng.uniform(-20, -3)
        X = (X, np.kron(np.ones((m, m)), (Y + Y.T) / 2))
        truth = _exact_consensus(W0, X, L1, chi)
        Sm, LS = consensus_basis_factor(L1)
        C = np.kron((2.0 * chi) * LS, np.eye(N))
        v = lyapunov_verdict(W0, X, offset=C, offset_error=np.abs(C) * 2.0 ** -52, basis=Sm)
        assert v.holds in (True, None) and (v.holds is None or truth)
        decided += v.holds is True
    assert decided >= 8


def test_a_clearly_failing_inequality_is_not_escalated():
    # W0 = I is unstable: on the consensus block (the kernel of L1) X W0 + W0^T X = 2 X with
    # nothing to offset it, so the inequality fails by far more than any rounding; a higher
    # precision cannot make it hold, and none is tried
    L1 = np.array([[1.0, -1.0, 0.0], [-1.0, 2.0, -1.0], [0.0, -1.0, 1.0]])
    N = 3
    Sm, LS = consensus_basis_factor(L1)
    C = np.kron(2.0 * LS, np.eye(N))
    v = lyapunov_verdict(np.eye(9), np.eye(9), offset=C, offset_error=np.abs(C) * 2.0 ** -52,
                         basis=Sm)
    assert v.holds is not True
    assert v.precision == "double-double" and "below minus twice" in v.detail


def test_the_congruence_stage_decides_matrices_below_the_double_level_and_is_never_wrong():
    """lambda_min far below n u ||A||, either sign, against exact rational elimination: the
    verdict never contradicts it, and where it proves A > 0 it is by the congruence."""
    rng = np.random.default_rng(20261215)
    decided = congruence = 0
    for _ in range(24):
        A = ill_conditioned(rng)
        truth = exact_definite(A)
        v = definite_verdict(A)
        assert v.holds is None or v.holds == truth
        decided += v.holds is not None
        congruence += v.precision == "double-double congruence" and v.holds is True
    assert decided >= 20 and congruence >= 8


def test_a_double_double_w_is_proven_where_its_rounding_to_double_is_not():
    """W = W_hi + W_lo exactly, with a skew part so large that the rounding of W to double
    (W_lo dropped) moves X W + W^T X by more than its margin: given as parts, the exact W is
    proven Hurwitz by X; the leading part alone is not proven with W_lo as its error."""
    rng = np.random.default_rng(7)
    n = 5
    K = rng.normal(size=(n, n))
    K = (K - K.T) * 2.0 ** 60
    W_hi = K - np.eye(n)
    W_lo = np.triu(rng.uniform(-1, 1, (n, n)) * 2.0 ** -53 * np.abs(W_hi), 1)
    W_lo = W_lo - W_lo.T          # skew: X W + W^T X = -2 I exactly for X = I
    X = np.eye(n)
    v = lyapunov_verdict((W_hi, W_lo), X)
    assert v.holds is True and v.margin > 0.5
    assert v.margin <= 2.0
    assert lyapunov_verdict(W_hi, X, W_error=np.abs(W_lo) * 1.01).holds is not True
    # without the multi-float formation the double stage alone leaves it undecided
    short = lyapunov_verdict((W_hi, W_lo), X, extended=False)
    assert short.holds is None and short.precision == "double" and v.precision != "double"



def test_an_input_error_is_weighed_entry_by_entry_and_never_hides_instability():
    """W = -I with X = diag(1, 1e12): an error of 1e-2 on W's second diagonal entry, weighed
    by the second diagonal entry of W^T X + X W alone, leaves every W within it stable, and is
    proven so (as a 2-norm bound, scaled by the first entry's weight, it is 1e10 times the
    margin); an error of 2 there admits W_22 = +1, and then nothing is proven."""
    W = -np.eye(2)
    X = np.diag([1.0, 1e12])
    small = np.array([[0.0, 0.0], [0.0, 1e-2]])
    assert lyapunov_verdict(W, X, W_error=small).holds is True
    big = np.array([[0.0, 0.0], [0.0, 2.0]])
    assert lyapunov_verdict(W, X, W_error=big).holds is not True
    # the same with the errors off the diagonal, where they couple the two scales
    assert lyapunov_verdict(W, X, W_error=np.array([[0.0, 1e-7], [1e-7, 0.0]])).holds is True
    assert lyapunov_verdict(W, X, W_error=np.array([[0.0, 1.0], [1.0, 0.0]])).holds is not True

def test_a_repeated_block_product_agrees_with_the_dense_one_within_both_bounds():
    """(1 1^T (x) Y) W from the sum of W's block rows against the dense three-term product
    (a second method): their sums differ by no more than the two bounds together."""
    from lmi.proofs.definite import mf_product as _mf_product
    from lmi.proofs.verify import _repeated_product
    rng = np.random.default_rng(11)
    m, N = 5, 4
    Y = rng.normal(size=(N, N))
    W = rng.normal(size=(m * N, m * N)) * np.exp(rng.uniform(-20, 20, size=(m * N, m * N)))
    X = np.kron(np.ones((m, m)), Y)
    P1, b1 = _repeated_product(Y, W)
    P2, b2 = _mf_product(X, W)
    gap = np.abs((P1[0] - P2[0]) + (P1[1] - P2[1]) + (P1[2] - P2[2]))
    assert np.all(gap <= (b1 + b2) * 1.01 + 4 * 2.0 ** -53 * np.abs(P1[2]) + 1e-300)
    # and the bound is that of a three-term product, far below double's rounding
    scale = np.tile(np.abs(Y) @ sum(np.abs(W[k * N:(k + 1) * N]) for k in range(m)), (m, 1))
    assert np.all(b1 <= 2.0 ** -100 * scale)


def test_an_x_verdict_passed_in_decides_as_the_verdict_of_x_itself():
    """One X against several W: its definite_verdict passed in gives the same verdicts, on
    stable and unstable W (the exact answer by eigenvalues), and an X proven not definite
    fails every W."""
    rng = np.random.default_rng(20261219)
    n = 12
    X = np.diag(rng.uniform(1.0, 3.0, n))
    vx = definite_verdict(X)
    for shift in (-2.0, -0.2, 4.0):
        W = rng.standard_normal((n, n)) * 0.3 + shift * np.eye(n)
        a, b = lyapunov_verdict(W, X), lyapunov_verdict(W, X, x_verdict=vx)
        assert (a.holds, a.precision) == (b.holds, b.precision)
        if a.holds:
            assert np.linalg.eigvals(W).real.max() < 0
    neg = -np.eye(n)
    v = lyapunov_verdict(-np.eye(n), neg, x_verdict=definite_verdict(neg))
    assert v.holds is not True


def test_a_negative_or_nan_bound_is_an_input_error_never_a_larger_margin():
    """A bound that is negative or NaN would enlarge the margin it is meant to shrink."""
    from ocp import InputError
    from lmi.proofs.verify import definite_verdict, inertia_verdict, lyapunov_verdict
    eye = np.eye(2)
    for bad in (-10.0, float("nan")):
        with pytest.raises(InputError):
            lyapunov_verdict(-eye, eye, offset_error=bad)
        with pytest.raises(InputError):
            definite_verdict(-eye, formation_error=bad)
        with pytest.raises(InputError):
            lyapunov_verdict(-eye, eye, W_error=np.full((2, 2), bad))
        with pytest.raises(InputError):
            inertia_verdict(-eye, eye, W_error=np.full((2, 2), bad))
    with pytest.raises(InputError):
        lyapunov_verdict(-eye, eye, offset_error=-np.ones((2, 2)))
    # an honest bound of zero, and an infinite one, are taken (the latter proves nothing)
    assert lyapunov_verdict(-eye, eye, offset_error=0.0).holds is True
    assert definite_verdict(eye, formation_error=float("inf")).holds is not True


def test_an_empty_matrix_is_an_input_error_and_nan_is_not_definite():
    from ocp import InputError
    from lmi.interior.newton import cholesky_ok
    from lmi.proofs.verify import definite_verdict, lyapunov_verdict
    with pytest.raises(InputError):
        definite_verdict(np.zeros((0, 0)))
    with pytest.raises(InputError):
        lyapunov_verdict(np.zeros((0, 0)), np.zeros((0, 0)))
    assert not cholesky_ok(np.array([[np.nan, 0.0], [0.0, 1.0]]))
    assert not cholesky_ok(np.array([[np.inf, 0.0], [0.0, 1.0]]))
    assert cholesky_ok(np.eye(2))


def test_consensus_definite_decides_a_consensus_block_far_below_z():
    """X = I (x) Z + 1 1^T (x) Y with Z + m Y = diag(+-2^-40, 1, ...), every entry dyadic so
    that Y = (C - Z) / m and X are exact: X's eigenvalues are exactly C's and Z's. The
    blockwise verdict proves the positive case, never the negative one, while X's verdict at
    full order cannot decide the positive one (its rounding level is that of ||X||)."""
    from lmi.proofs.verify import consensus_definite
    rng = np.random.default_rng(5)
    m, N = 8, 12
    Zi = rng.integers(-4, 5, (N, N)).astype(float)
    Z = (Zi + Zi.T) / 2 + 2.0 ** 7 * np.eye(N)          # dyadic, diagonally dominant: Z > 0
    for sign in (1.0, -1.0):
        C = np.eye(N)
        C[0, 0] = sign * 2.0 ** -40
        Y = (C - Z) / m                                  # exact: dyadic with few bits
        assert np.array_equal(Z + m * Y, C)
        X = np.kron(np.eye(m), Z) + np.kron(np.ones((m, m)), Y)
        v = consensus_definite(Z, Y, m)
        if sign > 0:
            assert v.holds is True and 0 < v.margin <= 2.0 ** -40
            assert definite_verdict(X, escalate=False).holds is not True
        else:
            assert v.holds is not True
