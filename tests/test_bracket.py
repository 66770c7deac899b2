"""lmi.bracket and lmi.verify.inertia_verdict against eigenvalues (a second method) and a
bracket placed where it cannot hold."""

import numpy as np
import pytest
import scipy.linalg as sla

from lmi.bracket import coupling_error, proven_threshold_bracket
from lmi.verify import inertia_verdict
from ocp import minimal_psd_riccati
from ocp.observer import design_observer, error_matrix, stability_threshold


@pytest.fixture(scope="module")
def paper_design(paper):
    pr = paper.problem
    return pr, design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)


def test_paper_threshold_is_proven_within_1e_4(paper_design):
    pr, des = paper_design
    thr = stability_threshold(pr, des)["threshold"]
    b = proven_threshold_bracket(pr, des, thr)
    assert b["proven"] and b["relative_width"] <= 1e-4
    lo, hi = b["bracket"]
    assert lo < thr < hi
    # numpy's eigenvalues, a route apart from the proofs, agree at both ends
    assert np.linalg.eigvals(error_matrix(pr, des, lo)).real.max() > 0
    assert np.linalg.eigvals(error_matrix(pr, des, hi)).real.max() < 0


def test_a_bracket_around_a_wrong_threshold_is_not_proven(paper_design):
    pr, des = paper_design
    thr = stability_threshold(pr, des)["threshold"]
    b = proven_threshold_bracket(pr, des, 0.5 * thr)     # W is unstable all around 0.5 thr
    assert not b["proven"] and b["hi_proof"] is None and "stable end" in b["reason"]


def test_coupling_error_bounds_the_inverse_it_uses(paper_design):
    pr, des = paper_design
    W0, M, bound = coupling_error(pr, des)
    assert np.array_equal(W0 - 3.0 * M, error_matrix(pr, des, 3.0))
    assert np.all(bound >= 0) and bound.max() < 1e-6 * np.abs(M).max()


def test_inertia_verdict_never_calls_a_hurwitz_matrix_unstable():
    rng = np.random.default_rng(20261218)
    proven = 0
    for _ in range(100):
        n = int(rng.integers(2, 7))
        A = rng.normal(size=(n, n))
        shift = np.linalg.eigvals(A).real.max() + rng.uniform(-1.0, 1.0)
        W = A - shift * np.eye(n)
        X = rng.normal(size=(n, n))
        X = X + X.T
        unstable = np.linalg.eigvals(W).real.max() > 0
        for cand in (X, _lyapunov_or_none(W)):
            if cand is None:
                continue
            v = inertia_verdict(W, cand)
            assert v.holds in (True, None)
            if v.holds:
                assert unstable
                proven += 1
    assert proven >= 20


def _lyapunov_or_none(W):
    try:
        X = sla.solve_continuous_lyapunov(W.T, -np.eye(W.shape[0]))
    except (np.linalg.LinAlgError, ValueError):
        return None
    return (X + X.T) / 2 if np.all(np.isfinite(X)) else None
