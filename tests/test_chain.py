"""The Lyapunov chain of lmi.chains.chain against eigenvalues (a second, independent method)."""

from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from lmi.chains.chain import lyapunov_chain, verify_link
from lmi.proofs.certificate import certified_closed_form_fixed_T
from lmi.rung import RungResult, RungStatus
from ocp import minimal_psd_riccati
from ocp.observer import coupling_direction, design_observer, error_matrix, stability_threshold



@pytest.fixture(scope="module")
def paper_design(paper):
    pr = paper.problem
    return pr, design_observer(pr, minimal_psd_riccati(pr.Abar, pr.Bbar, pr.Qbar, pr.R).P)


def _abscissae(pr, d, chis, T_list=None):
    return np.array([np.linalg.eigvals(error_matrix(pr, d, c, T_list)).real.max() for c in chis])


def test_chain_certifies_the_paper_T_down_to_its_threshold(paper_design):
    # the structured certificate (closed form of (14)) holds from 535209 on; the chain must
    # close the gap to 1.01 x the bisected threshold (58.9), and eigenvalues on a dense grid
    # of the certified range must agree that W(chi) is Hurwitz there
    pr, d = paper_design
    tail = certified_closed_form_fixed_T(pr, d)
    assert tail.certified, tail.reason
    thr = stability_threshold(pr, d).threshold
    r = lyapunov_chain(pr, d, 1.01 * thr, tail.chi)
    assert r.certified, r.reason
    assert thr * (1 - 1e-6) <= r.chi <= 1.01 * thr
    grid = np.geomspace(r.chi, 2 * tail.chi, 400)
    assert (_abscissae(pr, d, grid) < 0).all()
    # the links overlap: no chi in [start, tail] is left uncovered
    iv = sorted((a, b) for a, _, b, _ in r.links)
    assert iv[0][0] <= r.start and iv[-1][1] >= r.tail
    assert all(iv[i + 1][0] <= iv[i][1] for i in range(len(iv) - 1))


def test_chain_started_below_the_threshold_is_not_certified(paper_design):
    pr, d = paper_design
    thr = stability_threshold(pr, d).threshold
    r = lyapunov_chain(pr, d, 0.95 * thr, 2 * thr)
    assert not r.certified and r.chi is None and "not Hurwitz" in r.reason


def test_forged_links_are_rejected(paper_design):
    # a verified link stretched below the threshold, or an indefinite P, must fail the check
    pr, d = paper_design
    thr = stability_threshold(pr, d).threshold
    r = lyapunov_chain(pr, d, 1.5 * thr, 1.6 * thr)
    assert r.certified, r.reason
    a, c, b, _ = r.links[0]
    W0, M = error_matrix(pr, d, 0.0), coupling_direction(pr, d)
    W = W0 - c * M
    w, V = np.linalg.eig(W)
    Vi = np.linalg.inv(V)
    P = (Vi.conj().T @ Vi).real
    from lmi.proofs.formation import coupling_parts
    data = coupling_parts(pr, d)
    assert verify_link(P, data, a, b)
    assert not verify_link(P, data, 0.9 * thr, b)        # W(0.9 thr) is not Hurwitz: no P works
    assert not verify_link(P - 2 * np.linalg.norm(P, 2) * np.eye(P.shape[0]), data, a, b)


def test_random_graphs_chain_agrees_with_eigenvalues():
    """On 10 seeded random graphs, a certified chain never reaches below the bisected
    threshold, and eigenvalues confirm W(chi) Hurwitz across the certified range; at least
    7 of the 10 chains are certified, and each of the others says why."""
    from .strategies import observer_cases
    certified = 0
    for pr, d in observer_cases(10, seed=7):
        thr = stability_threshold(pr, d).threshold
        tail = certified_closed_form_fixed_T(pr, d)
        assert thr is not None and tail.certified and tail.chi > thr
        r = lyapunov_chain(pr, d, 1.05 * thr, tail.chi, max_links=200)
        if not r.certified:
            assert r.reason
            continue
        certified += 1
        assert r.chi >= thr * (1 - 1e-6)
        grid = np.concatenate([np.geomspace(max(r.chi, 1e-12), tail.chi, 200), [r.chi]])
        assert (_abscissae(pr, d, grid) < 0).all()
    assert certified >= 7


def test_a_creeping_chain_stops_at_its_first_link_and_a_paper_one_does_not():
    from lmi.chains.chain import too_slow
    # a link that advances by 1e-7 of chi cannot reach a tail six decades up in 399 links
    why, by_clock = too_slow(1e4, 1e4 * (1 + 1e-7), 1e10, 399)
    assert "links away" in why and not by_clock
    # the paper chain's first link (about 2 %) is within the factor: links reach farther later
    assert too_slow(59.5, 60.8, 5.35e5, 399) == (None, False)


def test_a_chain_projected_past_the_users_time_limit_stops_and_one_within_it_does_not():
    from lmi.chains.chain import too_slow
    # 1 % per link and 2 s per link: five decades are ~1160 links, ~2300 s, against 300 s
    why, by_clock = too_slow(8.0e4, 8.08e4, 1e10, 399, seconds_per_link=2.0, time_left=300.0,
                              mean_growth=1.01)
    assert why is not None and "time limit" in why and by_clock
    # the same pace to a tail 2.6 x up: ~96 links, ~190 s, within 3 x the time left
    assert too_slow(8.0e6, 8.08e6, 2.1e7, 399, seconds_per_link=2.0, time_left=300.0,
                     mean_growth=1.01) == (None, False)
    # one narrow last link is no trend: the time rule reads the mean advance
    assert too_slow(1.2e7, 1.2e7 * (1 + 5e-4), 2.1e7, 300, seconds_per_link=0.8,
                     time_left=240.0, mean_growth=1.006) == (None, False)
    # without a time limit (the default) the clock decides nothing
    assert too_slow(8.0e4, 8.08e4, 1e10, 399, seconds_per_link=2.0,
                     mean_growth=1.01) == (None, False)


def test_a_chain_whose_start_is_inside_the_rounding_band_is_not_attempted(paper_design,
                                                                          monkeypatch):
    """Inside the band where double precision does not decide the sign of W(chi)'s abscissa,
    the chain's own first step (an eigen-decomposition and that eigenvalue's level) finds no
    link either; the ladder then says so without building one, and builds the chain in the
    split's coordinates instead."""
    from lmi import ladder
    from lmi.chains.chain import _link
    from lmi.ladder import chain_rungs as cr
    from lmi.ladder.context import LadderContext
    pr, d = paper_design
    th = stability_threshold(pr, d)
    band = th.rounding_band_relative
    W0, M = error_matrix(pr, d, 0.0), coupling_direction(pr, d)
    from lmi.proofs.formation import coupling_parts
    link, why = _link(coupling_parts(pr, d), W0, M, th.threshold * (1 + band / 2), th.threshold)
    assert link is None and "Hurwitz" in why
    # a band wider than the chain's margin: no chain is built for the paper's T

    def no_chain(*args, **kwargs):
        raise AssertionError("a chain was built inside the rounding band")
    monkeypatch.setattr(cr, "lyapunov_chain", no_chain)
    wide = replace(th, rounding_band_relative=2 * ladder.CHAIN_MARGIN)
    ctx = LadderContext(pr, d, ladder.LadderSettings(), wide)
    # no co-design certified, so only the paper's T has a chain to build, down from the
    # consensus Lyapunov rung's tail
    from lmi.ladder.consensus_lyapunov import KEY, consensus_lyapunov
    c = consensus_lyapunov(pr, d, th.threshold)
    tail = RungResult(KEY, c.chi, c.effective_gain, True)
    none = RungResult("codesign", certified=False, reason="")
    lmis = {"codesign_common": none, "codesign_per_leader": none}
    rungs, chains, _ = cr.chain_rungs(ctx, lmis, tail)
    # the chain in the split's coordinates is built instead, down from the tail, and says why
    r = rungs["chain_fixed_T"]
    assert r.certified and "inside the band" in r.reason and th.threshold <= r.chi < c.chi
    assert set(chains) == {"chain_fixed_T"} and chains["chain_fixed_T"]["kinds"] == {
        "split": chains["chain_fixed_T"]["links"]}
    # without a budget for it, nothing is built and the reason says so: the tail alone
    rungs, chains, _ = cr.chain_rungs(ctx, lmis, tail, split_budget=cr.SharedBudget(0.0))
    r = rungs["chain_fixed_T"]
    assert "no chain in the split's coordinates" in r.reason
    assert (r.chi, r.proof_of, chains["chain_fixed_T"]["links"]) == (c.chi, KEY, 0)


@given(st.floats(1e-3, 1e12), st.floats(1.0001, 1e6), st.integers(1, 400))
@settings(max_examples=200, deadline=None)
def test_the_least_useful_link_end_is_where_the_creep_rule_stops_a_chain(before, ratio, left):
    """A link ending at the least useful end is accepted by the chain's creep rule, one ending
    a little below it is stopped: skipping the proof of such a link changes no outcome."""
    from lmi.chains.chain import _least_useful_end, too_slow
    tail = before * ratio
    end = _least_useful_end(before, tail, left)
    assert before < end <= tail
    if end < tail * (1 - 1e-9):
        assert too_slow(before, end * (1 + 1e-9), tail, left)[0] is None
    below = before + (end - before) * (1 - 1e-3)
    if below > before:
        assert too_slow(before, below, tail, left)[0] is not None


def test_a_modal_chain_without_a_link_at_a_size_beyond_escalation_is_not_repeated(
        paper_design, monkeypatch):
    """Once a modal chain verified no link at a size where its ends cannot escalate beyond
    double-double, the later designs' modal chains are not built: their reason says why, and
    the chain in the split's coordinates is still tried for them."""
    from lmi import ladder
    from lmi.chains.chain import ChainResult
    from lmi.ladder import chain_rungs as cr
    from lmi.ladder.context import LadderContext
    pr, d = paper_design
    th = stability_threshold(pr, d)
    none = RungResult("codesign", certified=False, reason="")
    lmis = {"codesign_common": none, "codesign_per_leader": none}
    built, split_tried = [], []

    def empty_chain(*args, **kwargs):
        built.append(1)
        return ChainResult(None, False, "no Lyapunov link verified", [], 1.0, 2.0, 0.1)

    def no_split(ctx, base, *args):
        split_tried.append(base)
        return None, "no split link"
    monkeypatch.setattr(cr, "lyapunov_chain", empty_chain)
    monkeypatch.setattr(cr, "_split_chain", no_split)
    monkeypatch.setattr(cr, "CHAIN_ESCALATE_MAX_DIM", pr.m * pr.N - 1)
    budget = cr.SharedBudget(10.0)
    ctx = LadderContext(pr, d, ladder.LadderSettings(), th)
    for _ in range(2):
        rungs, _, _ = cr.chain_rungs(ctx, lmis, none, ("fixed_T",), budget)
    assert built == [1] and split_tried == ["fixed_T", "fixed_T"]
    assert "verified no link" in budget.modal_hopeless


def test_a_chain_without_a_link_is_its_tails_certificate(paper_design, monkeypatch):
    """Where no link is added below a certified tail, the design's chain is the tail itself:
    the same chi, the tail rung's certificate and re-run shared, not recomputed; numpy's
    spectrum agrees that W(chi) is Hurwitz there."""
    from lmi import ladder
    from lmi.ladder.consensus_lyapunov import KEY, consensus_lyapunov
    from lmi.ladder import chain_rungs as cr
    from lmi.ladder import run
    from lmi.ladder.context import LadderContext
    from lmi.ladder.record import certificates
    pr, d = paper_design
    th = stability_threshold(pr, d)
    c = consensus_lyapunov(pr, d, th.threshold)
    assert c.certified
    tail = RungResult(KEY, c.chi, c.effective_gain, True, solver=c.solver,
                      proof=(c.checks["verdict"], "X", "independent"))
    monkeypatch.setattr(cr, "_links", lambda *a, **k: (None, "no link proven", False))
    none = RungResult("codesign", certified=False, reason="")
    ran = []
    ctx = LadderContext(pr, d, ladder.LadderSettings(), th,
                        rerun=lambda chi, T: ran.append(chi) or chi)
    rungs, chains, chain_chi = cr.chain_rungs(ctx, {}, tail, ("fixed_T",))
    r = rungs["chain_fixed_T"]
    assert r.certified and r.chi == c.chi and r.proof_of == KEY and "no link" in r.reason
    assert chains["chain_fixed_T"]["links"] == 0 and chain_chi["fixed_T"] == c.chi
    assert np.linalg.eigvals(error_matrix(pr, d, r.chi)).real.max() < 0
    reruns, proofs = run._reruns_and_proofs(ctx, [tail, none, r], {})
    assert ran == [c.chi] and reruns == {KEY: c.chi, "chain_fixed_T": c.chi} and not proofs
    cert = certificates([tail, r], proofs)
    assert list(cert) == [KEY, "chain_fixed_T"]
    assert cert["chain_fixed_T"]["point"] == "chain: every chi above it"
    assert {k: v for k, v in cert["chain_fixed_T"].items() if k not in ("point", "independent")} \
        == {k: v for k, v in cert[KEY].items() if k not in ("point", "independent")}


def test_the_per_leader_rung_takes_a_lower_common_point_and_its_chain():
    """T_j = T for every leader is a point of the per-leader LMI: where the common-T
    co-design's certified effective gain is lower, or the per-leader one is not certified,
    the per-leader rung takes that point, its own threshold and, later, its chain; where the
    per-leader one is lower it is kept."""
    from lmi.ladder.chain_rungs import shared_chain
    from lmi.ladder.context import OwnThreshold
    from lmi.ladder.rungs import common_point_per_leader
    T = [np.eye(2)] * 3
    common = RungResult("codesign_common", 10.0, 10.0, True, 1.0, "common's proof",
                        solver="Riccati elimination", T_list=T,
                        status=RungStatus.RESTRICTED, restriction="T = I",
                        own_threshold=OwnThreshold(9.0, "spectral bisection"))
    for per, taken in ((RungResult("codesign_per_leader", 3.0, 20.0, True, 5.0, "barrier's",
                                   solver="barrier"), True),
                       (RungResult("codesign_per_leader", certified=False, reason="failed",
                                   solver="barrier"), True),
                       (RungResult("codesign_per_leader", 2.0, 5.0, True, 5.0, "barrier's",
                                   solver="barrier"), False)):
        lmis = {"codesign_common": common, "codesign_per_leader": per}
        common_point_per_leader(lmis)
        p = lmis["codesign_per_leader"]
        if not taken:
            assert p is per and p.own_threshold is None
            continue
        assert (p.chi, p.effective_gain, p.T_list, p.proof_of) == (10.0, 10.0, T,
                                                                  "codesign_common")
        assert "common's proof" in p.reason and per.reason in p.reason
        assert p.own_threshold == common.own_threshold
        assert p.point == common.point == "feasible: restricted to T = I"
        chain = RungResult("chain_codesign_common", 9.5, 9.5, True, 2.0, "two links",
                           T_list=T)
        rungs, chains, chi = {"chain_codesign_common": chain}, {"chain_codesign_common": {}}, {
            "codesign_common": 9.5}
        shared_chain(lmis, rungs, chains, chi)
        s = rungs["chain_codesign_per_leader"]
        assert (s.chi, s.certified, s.proof_of) == (9.5, True, "chain_codesign_common")
        assert chi["codesign_per_leader"] == 9.5 and "chain_codesign_per_leader" in chains


def test_a_per_leader_co_design_that_does_not_fit_is_not_run_beside_a_certified_common_point(
        paper_design, monkeypatch):
    """Where the full per-leader Newton system does not fit (its workspace limit set between
    the common-T and the per-leader one's), the restricted per-leader barrier is not run
    while the common-T co-design is certified: the rung says why and takes that point, whose
    certificate (lmi.proofs.verify) holds; where the common one is not certified it runs."""
    import lmi.interior.codesign_barrier as cb
    from lmi.interior.codesign_barrier import barrier_workspace_bytes
    from lmi.ladder import LadderContext, LadderSettings
    from lmi.ladder import rungs as lr
    pr, d = paper_design
    th = stability_threshold(pr, d)
    monkeypatch.setattr(cb, "MAX_HESSIAN_BYTES", 2 * barrier_workspace_bytes(pr.m, pr.N, False))
    calls = []
    real = lr.codesign

    def counted(problem, design, per_leader=True, **kw):
        calls.append(per_leader)
        return real(problem, design, per_leader=per_leader, **kw)
    monkeypatch.setattr(lr, "codesign", counted)
    ctx = LadderContext(pr, d, LadderSettings(), th)
    lmis, collect = lr.lmi_rungs(ctx)
    assert calls == [False] and collect() == {}
    p = lmis["codesign_per_leader"]
    assert not p.certified and p.status is RungStatus.NOT_RUN and "does not fit" in p.reason
    lr.common_point_per_leader(lmis)
    p, c = lmis["codesign_per_leader"], lmis["codesign_common"]
    assert p.certified and p.proof_of == "codesign_common" and p.chi == c.chi
    # where the common-T co-design is not certified, the restricted per-leader one runs
    monkeypatch.setattr(lr, "codesign_rung", lambda ctx_, per, **k: (
        real(ctx_.problem, ctx_.design, per_leader=True, gflop=300.0) if per else
        RungResult("codesign_common", certified=False, reason="failed",
                   status=RungStatus.FAILED)))
    here, _ = lr.lmi_rungs(ctx)
    p = here["codesign_per_leader"]
    assert "s_j T" in p.reason and p.restriction == "T_j = s_j T"
    assert p.point == "feasible: restricted to T_j = s_j T"
