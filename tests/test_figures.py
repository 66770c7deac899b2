"""The run figures keep fixed margins (no cropping pass): every one of them, drawn from each
committed run, must keep its labels, ticks, legend and title inside the canvas."""

import json
from pathlib import Path

import matplotlib
import numpy as np
import pytest

matplotlib.use("Agg")

from scenarios.loader import bundled_scenarios, load_scenario  # noqa: E402
from scenarios.records import run_from_dict  # noqa: E402
from scenarios.report import figures  # noqa: E402

RUNS = Path(__file__).parents[1] / "docs" / "data" / "runs"
LARGE = Path(__file__).parents[1] / "scenarios" / "files" / "large"


def _trajectories(sc, run):
    """Trajectories of the shapes a run writes, spanning the predicted limits (the layout
    depends on the tick labels' widths, which the range sets)."""
    rng = np.random.default_rng(7)
    pr, out = sc.problem, {}
    t = np.linspace(0.0, 30.0, 200)
    c = run.core.centralized
    if c is not None and c.p_predicted is not None:
        out["central_t"] = t
        out["central_x"] = c.p_predicted * rng.uniform(-1.2, 1.2, (t.size, pr.n + pr.m))
    d = run.observer.distributed if run.observer is not None else None
    if d is not None and d.status == "ok":
        out["dist_t"] = t
        out["dist_xbar"] = d.p_predicted * rng.uniform(-1.2, 1.2, (t.size, pr.n + pr.m))
        out["dist_errors"] = 10.0 ** rng.uniform(-19, 2, (t.size, pr.m))
        out["dist_chi"] = np.array(3211.0)
    return out


@pytest.mark.parametrize("name", sorted(p.name for p in RUNS.iterdir()))
def test_run_figures_stay_inside_their_canvas(name, monkeypatch):
    run = run_from_dict(json.loads((RUNS / name / "results.json").read_text()))
    # a run of a scenario file that is not bundled: the packaged large grids
    sc = load_scenario(name if name in bundled_scenarios() else str(LARGE / f"{name}.toml"))
    checked = []

    def inside(fig):
        assert getattr(fig, "_fixed_margins", False), "a run figure is cropped, not laid out"
        fig.canvas.draw()
        box = fig.get_tightbbox(fig.canvas.get_renderer())
        w, h = fig.get_size_inches()
        title = fig.axes[0].get_title()
        # a point of slack: the tight box counts the line caps of the axes' frame
        assert box.x0 >= -1 / 72 and box.y0 >= -1 / 72, (title, box)
        assert box.x1 <= w + 1 / 72 and box.y1 <= h + 1 / 72, (title, box)
        checked.append(title)
        matplotlib.pyplot.close(fig)
        return b""

    monkeypatch.setattr(figures, "png_bytes", inside)
    figures.make_figures(sc, run, _trajectories(sc, run), [])
    assert checked
