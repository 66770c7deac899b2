"""lmi.verify against exact rational arithmetic: a verdict is never wrong, and it decides
where a plain double test is fooled."""

import numpy as np
import pytest

from benchmarks.verification import exact_lyapunov, skew_cancelling
from lmi.certificate import direct_definiteness
from lmi.verify import definite_verdict, lyapunov_verdict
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


def test_definite_verdict_escalates_to_mpmath_for_an_ill_conditioned_matrix():
    u = 2.0 ** -52
    pd = definite_verdict(np.array([[1.0, 1.0], [1.0, 1.0 + u]]))      # det = u > 0
    assert pd.holds is True and pd.precision.startswith("mpmath")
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
    from lmi.certificate import rung_proof
    from lmi.closed_form import closed_form_fixed_T
    from ocp.observer import design_observer, error_matrix
    from ocp.riccati import minimal_psd_riccati
    from scenarios import load_scenario
    pr = load_scenario("paper_3x3").problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    des = design_observer(pr, ric.P)
    chi = 1.01 * closed_form_fixed_T(des, pr.N)[0]
    v, matrix = rung_proof(pr, des, chi)
    assert v.holds is True and matrix == "blkdiag(T_j)" and v.margin > 0
    for chi in (0.0, 10.0, 30.0):
        # numpy's eigenvalues, a route apart from the verdict's, say W(chi) is unstable
        assert np.linalg.eigvals(error_matrix(pr, des, chi)).real.max() > 1e-6
        assert rung_proof(pr, des, chi)[0].holds is not True
