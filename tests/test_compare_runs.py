"""The runs made beside busy processes claim what the committed idle runs claim."""

import copy
import json
from pathlib import Path

import pytest

from benchmarks.compare_runs import claims, differences

DATA = Path(__file__).resolve().parent.parent / "docs" / "data"
LOADED = sorted(p.name for p in (DATA / "load").iterdir() if p.is_dir())


def _load(path):
    with open(path) as fh:
        return json.load(fh)


def test_the_loaded_runs_cover_both_7x7_grids():
    assert {"stripes_7x7", "checkerboard_7x7"} <= set(LOADED)


@pytest.mark.parametrize("name", LOADED)
def test_a_run_under_load_claims_what_the_idle_run_claims(name):
    idle = _load(DATA / "runs" / name / "results.json")
    busy = _load(DATA / "load" / name / "results.json")
    assert differences(claims(idle), claims(busy), 1e-6, skip=lambda _k: False) == []
    # the claims are there to compare: every rung certified, the chain at 1.01 x
    assert sum(bool(v) for v in busy["chi"]["certified"].values()) == 8
    assert busy["chi"]["chain"]["chain_fixed_T"]["ratio_to_own_threshold"] <= 1.0101
    assert busy["chi"]["wall_clock_stopped"] == []


def test_a_changed_chi_or_certificate_is_a_difference():
    run = _load(DATA / "runs" / "paper_3x3" / "results.json")
    other = copy.deepcopy(run)
    other["chi"]["chain_fixed_T"] *= 1 + 1e-5
    other["chi"]["certified"]["lmi_schur"] = False
    found = differences(claims(run), claims(other), 1e-6, skip=lambda _k: False)
    assert any("chi.chain_fixed_T" in f for f in found)
    assert any("chi.certified.lmi_schur" in f for f in found)
    # seconds and reasons are not claims
    other = copy.deepcopy(run)
    other["seconds"]["chi"] += 100.0
    other["chi"]["reason"]["lmi_schur"] = "reworded"
    assert differences(claims(run), claims(other), 1e-6, skip=lambda _k: False) == []
