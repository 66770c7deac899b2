import numpy as np
import pytest

from lmi.chi import certify, closed_form_fixed_T, closed_form_schur, lmi_fixed_T, lmi_schur
from ocp import minimal_psd_riccati
from ocp.observer import design_observer, error_matrix, paper_chi_bound, stability_threshold


@pytest.fixture(scope="module")
def small():
    from scenarios import load_scenario
    sc = load_scenario("path_5")
    pr = sc.problem
    ric = minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R)
    return pr, design_observer(pr, ric.P)


def test_schur_closed_form_is_paper_bound(small):
    pr, d = small
    assert closed_form_schur(d) == pytest.approx(paper_chi_bound(d), rel=1e-14)


def test_schur_lmi_reproduces_bound_16(small):
    pr, d = small
    r = lmi_schur(pr, d)
    assert r.certified, r.reason
    assert r.chi == pytest.approx(paper_chi_bound(d), rel=1e-3)   # inflated by the ladder
    assert r.chi >= paper_chi_bound(d) * (1 - 1e-9)


def test_fixed_T_lmi_matches_generalised_eigenvalue(small):
    pr, d = small
    r = lmi_fixed_T(pr, d)
    cf, top = closed_form_fixed_T(d, pr.N)
    assert top < 0   # Phi_cc = -I/m < 0 (sum Lambda_j = -I, K annihilates consensus)
    assert r.certified, r.reason
    assert r.chi == pytest.approx(cf, rel=2e-3)
    # at the closed form the condition is on the boundary: just below it is indefinite
    M = d.Phi - 2 * cf * (1 - 1e-6) * np.kron(d.L1, np.eye(pr.N))
    assert np.linalg.eigvalsh(M).max() > 0


def test_ladder_is_monotone_and_above_threshold(small):
    pr, d = small
    thr = stability_threshold(pr, d)["threshold"]
    cf, _ = closed_form_fixed_T(d, pr.N)
    assert thr <= cf * (1 + 1e-9) <= paper_chi_bound(d) * (1 + 1e-9)


def test_perturbed_certificate_is_rejected(small):
    pr, d = small
    cf, _ = closed_form_fixed_T(d, pr.N)
    bad = 0.9 * cf   # a claimed chi below the exact minimum of the LMI
    M = d.Phi - 2 * bad * np.kron(d.L1, np.eye(pr.N))
    ok, why, _ = certify(pr, d, "perturbed", bad, None, M, -1)
    assert not ok and "not negative definite" in why


def test_certifier_rejects_non_hurwitz(paper):
    pr = paper.problem
    d = design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)
    thr = stability_threshold(pr, d)["threshold"]
    chi = 0.5 * thr
    assert np.linalg.eigvals(error_matrix(pr, d, chi)).real.max() > 0
    # give the certifier a matrix that is (falsely) definite: the Hurwitz check must catch it
    ok, why, _ = certify(pr, d, "forged", chi, None, -np.eye(4), -1)
    assert not ok and "Hurwitz" in why
