"""No result depends on the clock: runs under a clock that runs ten times fast give the same
records, bit for bit, as under the real one (only the seconds differ)."""

import copy
import time

import pytest
from threadpoolctl import threadpool_limits

from ocp.clock import Deadline, now, use_clock
from scenarios import load_scenario
from scenarios.loader import parse_scenario
from scenarios.records import run_to_dict
from scenarios.results import to_jsonable
from scenarios.runner import run_scenario


def _timeless(x):
    """The record without what a clock measures (every key naming seconds)."""
    if isinstance(x, dict):
        return {k: _timeless(v) for k, v in x.items() if "seconds" not in k}
    return [_timeless(v) for v in x] if isinstance(x, list) else x


def _fast():
    t0 = time.perf_counter()
    return lambda: 10.0 * (time.perf_counter() - t0)


def _both(sc, sections):
    with threadpool_limits(limits=1):      # the same BLAS rounding for both runs
        real = to_jsonable(run_to_dict(run_scenario(sc, sections=sections)))
        with use_clock(_fast()):
            fast = to_jsonable(run_to_dict(run_scenario(sc, sections=sections)))
    return _timeless(real), _timeless(fast)


@pytest.mark.slow
def test_the_paper_scenario_is_the_same_under_a_fast_clock():
    real, fast = _both(load_scenario("paper_3x3"), ("core", "observer", "chi"))
    assert fast == real
    # the ladder's certified rungs are there to compare, and no limit of the user's bit
    assert sum(bool(v) for v in real["chi"]["certified"].values()) >= 6
    assert real["chi"]["wall_clock_stopped"] == []


@pytest.mark.slow
def test_a_small_grid_is_the_same_under_a_fast_clock():
    base = load_scenario("stripes_grid").raw
    data = copy.deepcopy(base)
    data["graph"].update(rows=3, cols=3)
    real, fast = _both(parse_scenario(data, "stripes_3x3.toml"),
                       ("core", "observer", "chi", "finite_horizon"))
    assert fast == real


def test_a_deadline_is_off_unless_the_user_sets_one():
    ticks = iter(range(10 ** 6))
    with use_clock(lambda: 1e9 * next(ticks)):     # a clock that leaps ahead
        off, on = Deadline(), Deadline(5.0)
        assert not off.passed(1e12) and off.left() is None and not off.hit
        assert on.passed() and on.hit
    assert now() > 0
