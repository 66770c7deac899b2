"""lmi.ladder.consensus_lyapunov against the spectrum of W(chi) (a second method), on the paper's
3 x 3 grid and on random connected graphs, and its proof's parts against inputs where they
must fail."""

import dataclasses

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings

from benchmarks.verification import exact_definite, ill_conditioned
from lmi.ladder.consensus_lyapunov import (IDENTITY_RESTRICTION, KEY, _Elimination, _proof,
                                    consensus_lyapunov, identity_codesign,
                                    laplacian_exactly_psd, slope_verdict)
from lmi.proofs import verify
from lmi.proofs.verify import definite_verdict
from ocp.errors import NotObservableError, NotStabilizableError, NumericalFailure
from ocp.observer import effective_gain, error_matrix, stability_threshold

from .problems import design_of
from .strategies import pattern_problems



@pytest.fixture(scope="module")
def paper_case(paper):
    pr = paper.problem
    des = design_of(pr)
    thr = stability_threshold(pr, des).threshold
    return pr, des, thr, consensus_lyapunov(pr, des, thr)


def _abscissa(pr, des, chi):
    return np.linalg.eigvals(error_matrix(pr, des, chi)).real.max()


def test_paper_3x3_is_certified_near_its_threshold_for_every_larger_chi(paper_case):
    pr, des, thr, r = paper_case
    assert r.key == KEY and r.certified, r.reason
    # no certificate can lie below the exact threshold; this one is within 3x of it (the
    # paper's own Lyapunov matrix, Z = T and Y = 0, needs 9084x)
    assert thr < r.chi < 3 * thr
    for k in (1.0, 3.0, 1e2, 1e5):      # numpy's eigenvalues, a route apart from the proof
        assert _abscissa(pr, des, k * r.chi) < 0


def test_the_same_lyapunov_matrix_is_proven_at_larger_chi(paper_case):
    """The monotonicity the rung rests on, checked by proving the inequality again, with the
    same X, at chi far above the certified one."""
    pr, des, thr, r = paper_case
    Z = r.checks["Z"]
    for k in (2.0, 1e3):
        assert _proof(pr, des, des.T, Z, r.Y, k * r.chi).holds is True


def test_without_its_consensus_term_the_matrix_does_not_prove_it(paper_case):
    pr, des, thr, r = paper_case
    Z = r.checks["Z"]
    assert _proof(pr, des, des.T, Z, np.zeros_like(Z), r.chi).holds is not True


def test_an_indefinite_slope_is_never_proven(paper_case):
    _, des, _, _ = paper_case
    T = des.T
    lam = np.linalg.eigvalsh(T)
    # T Z + Z T = 2 T (T - c I): indefinite for c between T's extreme eigenvalues
    Z = T - np.sqrt(lam[0] * lam[-1]) * np.eye(T.shape[0])
    assert slope_verdict(T, (Z + Z.T) / 2).holds is not True
    assert slope_verdict(T, np.eye(T.shape[0])).holds is True


def test_a_laplacian_is_accepted_only_when_exact():
    L = np.array([[2.0, -1.0, -1.0], [-1.0, 1.0, 0.0], [-1.0, 0.0, 1.0]])
    assert laplacian_exactly_psd(L) is None
    w = np.array([[0.3, -0.1, -0.2], [-0.1, 0.1, 0.0], [-0.2, 0.0, 0.2]])
    # 0.1 + 0.2 != 0.3 in binary: the first row does not sum to zero exactly
    assert "sum to zero" in laplacian_exactly_psd(w)
    assert "positive" in laplacian_exactly_psd(-L)
    assert "symmetric" in laplacian_exactly_psd(np.triu(L))


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.too_slow, HealthCheck.filter_too_much])
@given(pattern_problems(min_n=4, max_n=8))
def test_random_graphs_certificates_lie_above_the_threshold_and_hold(pr):
    """Wherever a certificate is given, W(chi) is Hurwitz there and above by its spectrum,
    and the bisected threshold is not above it."""
    if pr.m < 2:
        return
    try:
        des = design_of(pr)
    except (NotStabilizableError, NotObservableError, NumericalFailure):
        return      # the problem violates the paper's assumptions: no design to certify
    th = stability_threshold(pr, des)
    if th.threshold is None or th.status != "ok":
        return
    r = consensus_lyapunov(pr, des, th.threshold)
    if not r.certified:
        return
    assert r.chi >= th.threshold * (1 - 1e-9)
    for k in (1.0, 10.0, 1e4):
        assert _abscissa(pr, des, k * r.chi) < 0


def test_congruence_after_diagonal_scaling_is_never_wrong():
    """Matrices whose diagonal spans 2^-40..2^40 around an ill-conditioned core, either sign,
    against exact rational elimination: never contradicted, and most decided."""
    rng = np.random.default_rng(20261216)
    decided = 0
    for _ in range(16):
        A0 = ill_conditioned(rng, decades=(11, 13))
        d = np.ldexp(1.0, rng.integers(-20, 21, size=A0.shape[0]))
        A = A0 * np.outer(d, d)            # exact: powers of two
        v = definite_verdict(A)
        assert v.holds is None or v.holds == exact_definite(A)
        decided += v.holds is not None
    assert decided >= 12


def test_the_chain_of_the_paper_t_ends_on_the_lower_certified_tail(paper_case):
    from lmi.ladder import LadderContext, LadderSettings
    from lmi.ladder.chain_rungs import chain_tail
    from lmi.rung import RungResult
    from ocp.observer import ThresholdResult, ThresholdStatus
    pr, des, thr, r = paper_case
    th = ThresholdResult(ThresholdStatus.OK, thr)

    def tail(rung):
        t = chain_tail(LadderContext(pr, des, LadderSettings(), th), "fixed_T", {}, rung)[0]
        return t.chi, t.by, t.rung
    assert tail(RungResult(KEY, r.chi, certified=True)) == (r.chi, KEY, KEY)
    chi, by, rung = tail(RungResult(KEY, r.chi, certified=False))
    assert by == "closed form of (14)" and chi > 1e3 * r.chi and rung is None


@pytest.fixture(scope="module")
def identity_case(paper_case):
    pr, des, thr, _ = paper_case
    return identity_codesign(pr, des, effective_gain(thr, [des.T]))


def test_the_identity_point_lies_above_its_own_threshold_and_holds(paper_case, identity_case):
    """T = I: the certified chi is its effective gain, it is not below the exact threshold of
    W(chi) with T_j = I (spectral bisection, a second method), and numpy's spectrum is
    Hurwitz there and far above."""
    pr, des, _, _ = paper_case
    r = identity_case
    assert r.certified, r.reason
    assert all(np.array_equal(T, np.eye(pr.N)) for T in r.T_list)
    assert r.effective_gain == pytest.approx(r.chi, rel=1e-15)
    own = stability_threshold(pr, des, r.T_list, ceiling=r.chi).threshold
    assert own <= r.chi < 1.5 * own
    for k in (1.0, 10.0, 1e4):
        assert np.linalg.eigvals(error_matrix(pr, des, k * r.chi, r.T_list)).real.max() < 0
    assert r.restriction == IDENTITY_RESTRICTION and r.point.endswith(IDENTITY_RESTRICTION)


def test_no_common_t_certifies_a_lower_gain_with_z_identity(paper_case, identity_case):
    """The module's argument for T = I, checked by bisecting the least chi of the Riccati
    elimination with Z = I for random positive definite common T: none has an effective
    gain chi lambda_max(T^{-1}) below the identity point's bisected chi."""
    pr, des, _, _ = paper_case
    rng = np.random.default_rng(20261216)
    chi_I = identity_case.checks["bisected_chi"]
    for _ in range(3):
        B = rng.standard_normal((pr.N, pr.N))
        T = B @ B.T / pr.N + 0.2 * np.eye(pr.N)
        T = (T + T.T) / 2
        elim = _Elimination(pr, des, T)
        st = elim.setup(np.eye(pr.N))
        lam = float(np.linalg.eigvalsh(T).min())
        hi = chi_I * lam * 2.0 ** 20
        assert elim.consensus_block(st, hi) is not None
        chi_T = elim.least_chi(st, chi_I * lam / 2, hi, 1e-4)
        assert chi_T / lam >= chi_I * (1 - 2e-3)


def test_by_the_consensus_block_the_proof_holds_where_it_holds_and_only_there(paper_case,
                                                                             monkeypatch):
    """With the full order's stages kept from proving anything (as past their order on the
    larger grids), the inequality in the consensus basis is decided by blocks: the
    certificate's X is proven at its chi and far above it, and neither X without its
    consensus term nor X below the threshold (where numpy finds W(chi) unstable) is."""
    pr, des, thr, r = paper_case
    full_order = verify.scaled_stage
    monkeypatch.setattr(verify, "CONGRUENCE_MAX_DIM", 0)
    monkeypatch.setattr(verify, "scaled_stage",
                        lambda *a, **k: dataclasses.replace(full_order(*a, **k), margin=None))
    Z = r.checks["Z"]
    for k in (1.0, 1e3):
        v = _proof(pr, des, des.T, Z, r.Y, k * r.chi)
        assert v.holds is True and "by blocks" in v.detail
    assert _proof(pr, des, des.T, Z, np.zeros_like(Z), r.chi).holds is not True
    low = 0.5 * thr
    assert _abscissa(pr, des, low) > 0
    assert _proof(pr, des, des.T, Z, r.Y, low).holds is not True
