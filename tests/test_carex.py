"""The CAREX collection (Benner, Laub, Mehrmann 1995): the smallest PSD solution on every
example whose Q is positive semi-definite, against its residual and a second method.

The second method is scipy's CARE solver where its own residual is accurate, else the stable
invariant subspace of the Hamiltonian in 30-digit arithmetic (mpmath); P may differ from it
by up to its condition number times eps, which the result reports.
"""

import mpmath as mp
import numpy as np
import pytest
import scipy.linalg as sla

from ocp import InvalidMatrixError, care_residual, minimal_psd_riccati
from ocp.linalg import spectral_abscissa

from .problems import CAREX, carex, damped_spring_chain, vehicle_string

EPS = np.finfo(float).eps


def carex_relative_residual(A, B, Q, R, P):
    """max |Res(P)| / (max |P| max |A| + max |Q|), the collection's own measure."""
    res = care_residual(A, B, Q, R, P)
    return float(np.abs(res).max() / (np.abs(P).max() * np.abs(A).max() + np.abs(Q).max()))


def hamiltonian_reference(A, B, Q, R, digits=30):
    """The stabilizing solution X2 X1^-1 from the n stable eigenvectors of the Hamiltonian
    [[A, -G], [-Q, -A^T]], all in ``digits``-digit arithmetic."""
    with mp.workdps(digits):
        n = A.shape[0]
        G = B @ np.linalg.solve(R, B.T)
        H = mp.matrix(np.block([[A, -G], [-Q, -A.T]]).tolist())
        w, V = mp.eig(H)
        cols = [j for j in range(2 * n) if mp.re(w[j]) < 0]
        assert len(cols) == n
        X = V[:, cols[0]]
        for j in cols[1:]:
            X = X.T.tolist()
            X = mp.matrix([*X, list(V[:, j])]).T
        P = X[n:, :] * mp.inverse(X[:n, :])
        return np.array([[float(mp.re(P[i, j])) for j in range(n)] for i in range(n)])


#: Examples checked against the extended-precision Hamiltonian instead of scipy: scipy fails
#: on 12 and is inaccurate on 17 (its residual 4e-7), and these are small.
EXTENDED = (7, 12, 13, 14, 17)


@pytest.fixture(scope="module")
def solved():
    return {k: (carex(k), minimal_psd_riccati(*carex(k))) for k in CAREX}


@pytest.mark.parametrize("k", CAREX)
def test_carex_is_solved_to_optimal_with_its_residual(solved, k):
    (A, B, Q, R), res = solved[k]
    assert res.status == "optimal", (k, res.message, res.notes)
    assert carex_relative_residual(A, B, Q, R, res.P) <= 1e-10
    assert res.relative_residual <= 1e-10
    if np.linalg.eigvalsh((Q + Q.T) / 2).min() > 0:        # Q > 0: P^- is stabilizing
        assert spectral_abscissa(A - B @ np.linalg.solve(R, B.T @ res.P)) < 0


@pytest.mark.parametrize("k", CAREX)
def test_carex_against_a_second_method(solved, k):
    (A, B, Q, R), res = solved[k]
    # (A, Q) detectable in every example: the smallest PSD solution is the stabilizing one
    assert np.all(np.real(res.unobservable_eigenvalues) < 0)
    if k in EXTENDED:
        ref = hamiltonian_reference(A, B, Q, R)
    else:
        ref = sla.solve_continuous_are(A, B, Q, R)
    assert res.condition is not None
    kappa = max(res.condition, 1.0)
    # both computations can be off by about kappa eps from the exact P
    assert np.linalg.norm(res.P - ref) <= 100 * kappa * EPS * np.linalg.norm(ref), (k, kappa)


def test_carex_12_decides_its_unobservable_subspace_again():
    """Q > 0 with condition 1e12: at the default tolerance its 1e-6 eigen-direction looks
    unobservable, and A is unstable there (rate +1e6), so P would leave it uncontrolled at an
    infinite cost; the decision is taken again and the stabilizing P kept."""
    res = minimal_psd_riccati(*carex(12))
    assert res.rank_decision and "kept the strict decision" in res.rank_decision
    assert res.unobservable_dim == 0 and res.status == "optimal"


def test_carex_14_reports_its_sensitivity():
    """Eigenvalues +-1e-6 +- i: the closed loop is barely stable, two accurate solutions differ
    in their fourth digit, and the condition estimate says so."""
    A, B, Q, R = carex(14)
    res = minimal_psd_riccati(A, B, Q, R)
    ref = sla.solve_continuous_are(A, B, Q, R)
    diff = np.linalg.norm(res.P - ref) / np.linalg.norm(ref)
    assert res.condition > 1e11 and diff <= 100 * res.condition * EPS
    assert diff > 1e-8           # the digits the condition number says are not there


@pytest.mark.parametrize("k", (3, 4, 11))
def test_an_indefinite_q_is_refused(k):
    with pytest.raises(InvalidMatrixError, match="Q must be positive semi-definite"):
        minimal_psd_riccati(*carex(k))


@pytest.mark.parametrize("l, q", [(5, 10.0), (12, 1.0), (20, 100.0)])
def test_vehicle_string_with_other_parameters(l, q):
    A, B, Q, R = vehicle_string(l, q)
    res = minimal_psd_riccati(A, B, Q, R)
    assert res.status == "optimal" and carex_relative_residual(A, B, Q, R, res.P) <= 1e-10


@pytest.mark.parametrize("l, k", [(10, 0.25), (30, 1.0), (45, 0.25)])
def test_damped_spring_chain_with_other_parameters(l, k):
    A, B, Q, R = damped_spring_chain(l, k)
    res = minimal_psd_riccati(A, B, Q, R)
    assert res.status == "optimal" and carex_relative_residual(A, B, Q, R, res.P) <= 1e-10
    ref = sla.solve_continuous_are(A, B, Q, R)          # Q = I: scipy is accurate here
    assert np.linalg.norm(res.P - ref) <= 100 * res.condition * EPS * np.linalg.norm(ref)
