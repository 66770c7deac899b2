import runpy
from pathlib import Path

import pytest

DEMOS = sorted((Path(__file__).parents[1] / "scenarios" / "demos").glob("d*.py"))


@pytest.mark.parametrize("path", DEMOS, ids=[p.stem for p in DEMOS])
def test_demo_runs_headless(path, capsys):
    runpy.run_path(str(path), run_name="__main__")
    assert capsys.readouterr().out.strip()


def test_demo_facts():
    from scenarios.demos import d1_plain_lq_cannot_make_stripes as d1
    from scenarios.demos import d3_minimal_not_stabilizing as d3
    from scenarios.demos import d5_how_loose_is_16 as d5
    assert d1.main() > 0.1
    cmp = d3.main()
    assert abs(cmp["closest_to_zero_minimal"][0]) < 1e-12
    bound, fixed, thr = d5.main()
    assert thr < fixed < bound
