"""lmi.chains.bracket and lmi.proofs.verify.inertia_verdict against eigenvalues (a second method) and a
bracket placed where it cannot hold."""

import numpy as np
import pytest
import scipy.linalg as sla

from lmi.chains.bracket import coupling_parts, proven_threshold_bracket, w_parts
from lmi.proofs.verify import inertia_verdict
from ocp import minimal_psd_riccati
from ocp.observer import design_observer, error_matrix, stability_threshold


@pytest.fixture(scope="module")
def paper_design(paper):
    pr = paper.problem
    return pr, design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)


def test_paper_threshold_is_proven_within_1e_4(paper_design):
    pr, des = paper_design
    thr = stability_threshold(pr, des).threshold
    b = proven_threshold_bracket(pr, des, thr)
    assert b["proven"] and b["relative_width"] <= 1e-4
    lo, hi = b["bracket"]
    assert lo < thr < hi
    # numpy's eigenvalues, a route apart from the proofs, agree at both ends
    assert np.linalg.eigvals(error_matrix(pr, des, lo)).real.max() > 0
    assert np.linalg.eigvals(error_matrix(pr, des, hi)).real.max() < 0


def test_a_bracket_around_a_wrong_threshold_is_not_proven(paper_design):
    pr, des = paper_design
    thr = stability_threshold(pr, des).threshold
    b = proven_threshold_bracket(pr, des, 0.5 * thr)     # W is unstable all around 0.5 thr
    assert not b["proven"] and b["hi_proof"] is None and "stable end" in b["reason"]


def test_w_parts_bound_covers_w_formed_with_exact_inverses(paper_design):
    """W^(chi) in multi-float and its bound against W^(chi) formed in mpmath at 300 bits
    with the exact inverses of the float T_j (a second method, no double-double)."""
    import mpmath
    pr, des = paper_design
    chi = 61.25
    W, bound = w_parts(coupling_parts(pr, des), chi)
    with mpmath.workprec(300):
        Ti = mpmath.inverse(mpmath.matrix(des.T.tolist()))
        W0 = error_matrix(pr, des, 0.0)
        m, N = pr.m, pr.N
        worst = 0.0
        for j in range(m):
            for k in range(m):
                for a in range(N):
                    for b in range(N):
                        exact = (mpmath.mpf(W0[j * N + a, k * N + b])
                                 - mpmath.mpf(chi) * des.L1[j, k] * Ti[a, b])
                        got = sum(mpmath.mpf(c[j * N + a, k * N + b]) for c in W)
                        gap = abs(got - exact)
                        assert gap <= bound[j * N + a, k * N + b]
                        worst = max(worst, float(gap / (abs(exact) + 1e-300)))
    assert worst < 1e-25       # far beyond double: the inverses are double-double
    # and the bound is not vacuous either
    assert bound.max() < 1e-20 * np.abs(W[0]).max()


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


def test_stripes_grid_threshold_is_proven_within_1e_4_with_inverses_in_double_double():
    """m(n+m) = 494, where Ŵ formed with inverses in double cannot be proven within 4 % of
    its threshold: both ends are proven at the nearest offsets, and numpy's eigenvalues (a
    route apart from the proofs) agree."""
    from scenarios import load_scenario
    pr = load_scenario("stripes_grid").problem
    des = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    thr = stability_threshold(pr, des).threshold
    b = proven_threshold_bracket(pr, des, thr)
    assert b["proven"] and b["relative_width"] <= 1e-4, b["reason"]
    lo, hi = b["bracket"]
    assert np.linalg.eigvals(error_matrix(pr, des, lo)).real.max() > 0
    assert np.linalg.eigvals(error_matrix(pr, des, hi)).real.max() < 0
