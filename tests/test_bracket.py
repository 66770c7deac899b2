"""lmi.chains.bracket and lmi.proofs.verify.inertia_verdict against eigenvalues (a second method) and a
bracket placed where it cannot hold."""

import numpy as np
import pytest
import scipy.linalg as sla

from lmi.chains.bracket import proven_threshold_bracket
from lmi.proofs.formation import coupling_parts, w_parts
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
    """W^(chi) in multi-float and its bound against W^(chi) of the design's floats formed in
    mpmath at 300 bits: blkdiag(Abar - F_j C_j) + K and the exact inverses of the float T_j
    (a second method, no double-double)."""
    import mpmath
    pr, des = paper_design
    chi = 61.25
    data = coupling_parts(pr, des)
    W, bound = w_parts(data, chi)
    m, N = pr.m, pr.N
    with mpmath.workprec(300):
        Ti = mpmath.inverse(mpmath.matrix(des.T.tolist()))
        K = des.K_coupling
        W0 = mpmath.matrix(m * N, m * N)
        for j, (F, C) in enumerate(zip(des.F_list, des.C_list)):
            F, C = np.atleast_2d(F), np.atleast_2d(C)
            for a in range(N):
                for b in range(N):
                    W0[j * N + a, j * N + b] = mpmath.mpf(pr.Abar[a, b]) - mpmath.fsum(
                        mpmath.mpf(F[a, p]) * mpmath.mpf(C[p, b]) for p in range(F.shape[1]))
        for i in range(m * N):
            for k in range(m * N):
                W0[i, k] += mpmath.mpf(K[i, k])
        for j in range(m):
            for k in range(m):
                for a in range(N):
                    for b in range(N):
                        i, c = j * N + a, k * N + b
                        exact = W0[i, c] - mpmath.mpf(chi) * des.L1[j, k] * Ti[a, b]
                        got = sum(mpmath.mpf(part[i, c]) for part in W)
                        assert abs(got - exact) <= bound[i, c]
    # and the bound is not vacuous: far beyond double (W_0's products error-free, the
    # inverses triple-double)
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


def test_the_bracket_upper_end_is_a_ray(paper_design):
    """stable_above proves W(chi) Hurwitz for every chi >= hi: at once where a certificate of
    a lower ray is at hand, by a chain up to the certified closed form of (14) without one
    (numpy agrees along it), and never for an hi below the threshold."""
    from lmi.chains.bracket import stable_above
    pr, des = paper_design
    thr = stability_threshold(pr, des).threshold
    hi = thr * (1 + 4e-5)
    at_hand = stable_above(pr, des, hi, (0.99 * hi, "a ray at hand"))
    assert at_hand["holds"] and at_hand["links"] == 0 and "a ray at hand" in at_hand["by"]
    built = stable_above(pr, des, hi)
    assert built["holds"] and built["links"] >= 1 and "closed form of (14)" in built["by"]
    for chi in np.geomspace(hi, 1e3 * hi, 30):
        assert np.linalg.eigvals(error_matrix(pr, des, chi)).real.max() < 0
    below = stable_above(pr, des, 0.9 * thr)
    assert not below["holds"] and below["reason"]


def test_a_proven_bracket_needs_its_ray(paper):
    """observer.threshold_bracket_proven is true only with stable_above_hi proven; the
    observer section alone builds the ray up to the closed form's tail."""
    from scenarios.runner import run_scenario
    run = run_scenario(paper, sections=("core", "observer"))
    o = run.observer.observer
    ray = o.threshold_bracket_proof["stable_above_hi"]
    assert o.threshold_bracket_proven is (o.threshold_bracket_proof["proven"] and ray["holds"])
    assert ray["holds"] and "closed form of (14)" in ray["by"]


def test_past_the_full_orders_limit_the_bracket_rests_on_the_split_alone(paper_design,
                                                                          monkeypatch):
    """With the limits lowered to paper_3x3's size, as on grids past them: both ends are
    proven in the split's coordinates by blocks (numpy agrees at both), the unit Lyapunov
    fallback is not tried, and the ray is not built without a certificate at hand."""
    from lmi.chains import bracket as br
    from lmi.proofs import split_verdict as sv
    pr, des = paper_design
    monkeypatch.setattr(br, "UNIT_LYAPUNOV_MAX_DIM", 0)
    monkeypatch.setattr(sv, "CONGRUENCE_MAX_DIM", 0)
    thr = stability_threshold(pr, des).threshold
    b = proven_threshold_bracket(pr, des, thr)
    assert b["proven"] and b["relative_width"] <= 1e-4
    assert "by blocks" in b["hi_proof"]["detail"] and "by blocks" in b["lo_proof"]["detail"]
    lo, hi = b["bracket"]
    assert np.linalg.eigvals(error_matrix(pr, des, lo)).real.max() > 0
    assert np.linalg.eigvals(error_matrix(pr, des, hi)).real.max() < 0
    wrong = proven_threshold_bracket(pr, des, 0.5 * thr)
    assert not wrong["proven"] and "unit Lyapunov solution not tried" in wrong["reason"]
    ray = br.stable_above(pr, des, hi)
    assert not ray["holds"] and "not built" in ray["reason"]
