"""The teaching demos run headless, make their figures, and teach what they claim."""

import runpy
from pathlib import Path

import numpy as np
import pytest

DEMOS = sorted((Path(__file__).parents[1] / "scenarios" / "demos").glob("d*.py"))


@pytest.mark.parametrize("path", DEMOS, ids=[p.stem for p in DEMOS])
def test_demo_runs_as_a_script(path, tmp_path, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    runpy.run_path(str(path), run_name="__main__")
    assert capsys.readouterr().out.strip()
    assert list((tmp_path / "demo_figures").glob("*.png"))


def test_d1_plain_lq_goes_to_zero(tmp_path):
    from scenarios.demos import d1_plain_lq_cannot_make_stripes as d1
    f = d1.main(tmp_path)
    assert f["eigen_residual"] > 0.1 and f["final_norm_ratio"] < 1e-3
    assert (tmp_path / "d1_plain_lq.png").stat().st_size > 1000


def test_d2_integrator_reaches_the_pattern(tmp_path):
    from scenarios.demos import d2_integrator_fixes_it as d2
    f = d2.main(tmp_path)
    assert f["p_simulated"] == pytest.approx(f["p_predicted"], rel=1e-6)
    assert f["pattern_residual"] < 1e-6 and (tmp_path / "d2_integrator.png").exists()


def test_d3_stabilizing_solutions_cost_more(tmp_path):
    from scenarios.demos import d3_minimal_not_stabilizing as d3
    f = d3.main(tmp_path)
    assert f["zero_minimal"] < 1e-12
    costs = [r["cost"] for r in f["rows"]]
    assert all(c > f["J_inf"] for c in costs)
    assert all(b < a for a, b in zip(costs, costs[1:]))          # decreasing as eps -> 0
    assert all(r["slowest"] < 0 for r in f["rows"])               # no zero mode left
    assert (tmp_path / "d3_minimal_vs_stabilizing.png").exists()


def test_d4_errors_grow_below_and_decay_above_the_threshold(tmp_path):
    from scenarios.demos import d4_what_the_observer_does as d4
    f = d4.main(tmp_path)
    assert f["runs"][0.5]["ratio"] > 10 and f["runs"][2.0]["ratio"] < 1e-2
    chis, a = f["chis"], f["abscissa"]
    assert np.all(a[chis < 0.9 * f["threshold"]] > 0) and np.all(a[chis > 1.1 * f["threshold"]] < 0)
    assert (tmp_path / "d4_errors.png").exists() and (tmp_path / "d4_abscissa.png").exists()


def test_d5_the_ladder_descends(tmp_path):
    from scenarios.demos import d5_how_loose_is_16 as d5
    r = d5.main(tmp_path)["rungs"]
    bound, fixed, thr = r.values()
    assert thr < fixed < bound and (tmp_path / "d5_ladder.png").exists()


@pytest.mark.parametrize("path", DEMOS, ids=[p.stem for p in DEMOS])
def test_demo_as_a_notebook_shows_its_figures_inline(path, tmp_path, monkeypatch):
    """Each demo executed as a Jupyter notebook (nbclient, a python3 kernel) without an error
    in any cell, with its figures inline."""
    import jupytext
    import nbclient
    monkeypatch.chdir(tmp_path)
    nb = jupytext.read(str(path))
    nbclient.NotebookClient(nb, timeout=300, kernel_name="python3").execute()
    images = [o for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
              if "image/png" in o.get("data", {})]
    assert images
