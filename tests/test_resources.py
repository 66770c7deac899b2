"""The memory budget: a section that would not fit is refused before it starts, with the
numbers, and the run goes on; the estimates bound the measured peaks."""

import json
import os
import tomllib
from pathlib import Path

import pytest

import ocp.resources
from lmi.ladder import ladder_memory_bytes
from ocp.optimality import REFINE_MAX_INTERVALS
from ocp.resources import (horizon_memory_bytes, memory_budget_bytes, memory_refusal,
                           observer_memory_bytes)
from scenarios import load_scenario, parse_scenario
from scenarios.cli import main
from scenarios.loader import resolve_scenario
from scenarios.sections import observer_estimate

ROOT = Path(__file__).resolve().parents[1]


def test_the_budget_is_a_share_of_this_machine_or_the_override(monkeypatch):
    monkeypatch.delenv("PATTERNBENCH_MEMORY_BYTES", raising=False)
    budget, source = memory_budget_bytes()
    phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    assert 0 < budget <= phys and "GiB" in source
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", str(8 * 2**30))
    assert memory_budget_bytes() == (8.0 * 2**30, "PATTERNBENCH_MEMORY_BYTES")


def test_on_a_dask_worker_the_budget_is_a_share_of_its_memory_limit(monkeypatch):
    """Its nanny ends a worker near that limit, however much the machine has."""
    from dask.distributed import Client, LocalCluster
    monkeypatch.delenv("PATTERNBENCH_MEMORY_BYTES", raising=False)
    with LocalCluster(n_workers=1, processes=False, memory_limit=2**30,
                      dashboard_address=None) as cluster, Client(cluster) as client:
        budget, source = client.submit(memory_budget_bytes, pure=False).result()
    assert budget == ocp.resources.MEMORY_FRACTION * 2**30
    assert "Dask worker" in source and "1.0 GiB" in source
    assert memory_budget_bytes()[0] > budget       # off the worker: the machine's share


def test_a_bad_budget_is_one_line_and_exit_2(monkeypatch, tmp_path, capsys):
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", "8GB")
    assert main(["run", "paper_3x3", "--out", str(tmp_path / "o"), "--sections",
                 "core,observer", "--no-report", "--quiet", "--serial"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "PATTERNBENCH_MEMORY_BYTES" in err[0] and "'8GB'" in err[0]
    assert not (tmp_path / "o" / "results.json").exists()


def test_a_refusal_names_the_estimate_and_the_budget(monkeypatch):
    pr = load_scenario("paper_3x3").problem
    need, what = observer_memory_bytes(pr)
    d = pr.m * pr.N
    assert need == 8.0 * ocp.resources.OBSERVER_DENSE_ARRAYS * d * d and f"= {d}" in what
    floor = ocp.resources.SECTION_FLOOR_BYTES
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", str(need + floor))
    assert memory_refusal("observer", (need, what)) is None           # exactly fits
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", str(need + floor - 1))
    why = memory_refusal("observer", (need, what))
    assert why.startswith("the observer section would need") and "not started" in why


def test_a_run_refuses_what_does_not_fit_and_says_so(monkeypatch, tmp_path, capsys):
    pr = load_scenario("paper_3x3").problem
    # a budget below the observer's estimate (the core section is never refused)
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", str(observer_memory_bytes(pr)[0]))
    assert main(["run", "paper_3x3", "--out", str(tmp_path), "--sections", "core,observer,chi",
                 "--no-report", "--quiet", "--serial"]) == 0
    res = json.loads((tmp_path / "results.json").read_text())
    assert res["centralized"]["status"] == "ok"              # the core section still ran
    assert res["observer"]["status"] == "refused"
    assert "above the memory budget" in res["observer"]["reason"]
    assert res["chi"]["status"] == "not_applicable"          # nothing to climb without it
    assert "distributed observer: refused" in capsys.readouterr().out


def test_the_estimates_bound_the_measured_peaks():
    """Each section's estimate is at least the peak that benchmarks/section_memory.py
    measured on top of what ran before it (docs/data/bench/section_memory.json)."""
    rows = json.loads((ROOT / "docs/data/bench/section_memory.json").read_text())["rows"]
    base = tomllib.loads(Path(resolve_scenario("stripes_grid")).read_text())
    checked = 0
    for r in rows:
        if r["section"] == "core":
            continue
        base["graph"].update(rows=r["rows"], cols=r["cols"])
        sc = parse_scenario(base, "stripes_grid")
        est = {"observer": observer_estimate(sc.problem),
               "chi": ladder_memory_bytes(sc.problem, sc.lmi),
               "finite_horizon": horizon_memory_bytes(sc.problem, REFINE_MAX_INTERVALS)}
        need = est[r["section"]][0] + ocp.resources.SECTION_FLOOR_BYTES
        assert need >= r["added_bytes"], (r, est[r["section"]])
        checked += 1
    assert checked >= 6


@pytest.mark.parametrize("section", ["observer", "chi"])
def test_a_refused_section_keeps_its_status_through_results_json(section):
    from lmi.ladder import ChiLadder
    lad = ChiLadder.not_applicable("too big", 0.5, status="refused")
    back = ChiLadder.from_dict(lad.to_dict())
    assert back.status == "refused" and not back.computed and back.reason == "too big"


def test_sections_run_side_by_side_only_where_they_fit_together(monkeypatch):
    from scenarios.runner import _fit_side_by_side
    sc = load_scenario("stripes_7x7")
    pr = sc.problem
    together = (horizon_memory_bytes(pr, REFINE_MAX_INTERVALS)[0]
                + max(observer_estimate(pr)[0], ladder_memory_bytes(pr, sc.lmi)[0])
                + 2 * ocp.resources.SECTION_FLOOR_BYTES)
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", str(together))
    assert _fit_side_by_side(sc)
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", str(together - 1))
    assert not _fit_side_by_side(sc)


def test_a_refused_finite_horizon_section_names_the_mesh_cap_that_fits(monkeypatch):
    """Under a budget below the default graded mesh's estimate the section is refused with
    the largest [horizons] refine_max_intervals that fits; with that cap it runs, and one
    interval more would not fit."""
    import dataclasses
    import re

    from scenarios.sections import core_section, finite_horizon_tasks
    sc = load_scenario("stripes_7x7")
    per = horizon_memory_bytes(sc.problem, 1)[0]
    budget = ocp.resources.SECTION_FLOOR_BYTES + 3000.5 * per
    monkeypatch.setenv("PATTERNBENCH_MEMORY_BYTES", str(budget))
    core = core_section(sc)
    st = finite_horizon_tasks(sc, core)
    assert st.optimality.status == "refused"
    cap = int(re.search(r"refine_max_intervals to at most (\d+)", st.optimality.reason)[1])
    assert cap == 3000
    ok = dataclasses.replace(sc, horizons=dataclasses.replace(sc.horizons,
                                                              refine_max_intervals=cap))
    assert isinstance(finite_horizon_tasks(ok, core), list)
    assert memory_refusal("finite_horizon", horizon_memory_bytes(sc.problem, cap + 1))
