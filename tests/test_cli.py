import json
import subprocess
import sys
from pathlib import Path

import pytest

from scenarios.cli import main
from scenarios.loader import bundled_scenarios, load_scenario
from scenarios.results import fmt_to_accuracy

PAPER = (Path(__file__).parents[1] / "scenarios" / "files" / "paper_3x3.toml").read_text()


def test_bundled_scenarios_load():
    names = bundled_scenarios()
    assert {"paper_3x3", "checkerboard_7x7", "stripes_7x7"} <= set(names)
    for name in names:
        load_scenario(name)


def test_check_exit_codes(capsys):
    assert main(["check", "paper_3x3"]) == 0
    assert main(["check", "paper_3x3_wrong_a"]) == 1
    out = capsys.readouterr().out
    assert "FAILS" in out and "follower(s) 5" in out


def _bad(tmp_path, text, name="bad.toml"):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD_CASES = [
    ("malformed", "name = \n", "TOML"),
    ("unknown key", PAPER.replace("a = 4.0", "a = 4.0\nbeta = 2"), "[system] beta"),
    ("missing key", PAPER.replace("a = 4.0\n", ""), "[system] a"),
    ("alpha value", PAPER.replace("alpha = [1, 1, 1,", "alpha = [2, 1, 1,"), "[pattern] alpha"),
    ("alpha length", PAPER.replace("alpha = [1, 1, 1,", "alpha = [1, 1,"), "[pattern] alpha"),
    ("leader range", PAPER.replace("leaders = [3,", "leaders = [10,"), "[system] leaders"),
    ("leader repeat", PAPER.replace("leaders = [3, 2,", "leaders = [3, 3,"), "[system] leaders"),
    ("x0 length", PAPER.replace("x0 = [3.9,", "x0 = ["), "[initial] x0"),
    ("z0 length", PAPER.replace("z0 = [-1.9,", "z0 = ["), "[initial] z0"),
    ("graph", PAPER.replace("rows = 3", "rows = 0"), "[graph] rows"),
    ("graph kind", PAPER.replace('kind = "grid"', 'kind = "torus"'), "[graph] kind"),
    ("solver", PAPER.replace('solvers = ["hpipm", "ipopt"]', 'solvers = ["gurobi"]'),
     "[horizons] solvers"),
    ("chi", PAPER.replace("chi = 3211.0", 'chi = "large"'), "[observer] chi"),
    ("edges", PAPER.replace('kind = "grid"\nrows = 3\ncols = 3',
                            'kind = "edges"\nn = 3\nedges = [[1, 4]]'), "[graph] edges"),
    ("collocation cap", PAPER.replace('collocation = "radau"', 'collocation = "radau"\ncollocation_max_intervals = 1'),
     "[horizons] collocation_max_intervals"),
    ("kkt-qr limit", PAPER.replace('collocation = "radau"', 'collocation = "radau"\nkkt_qr_limit = 0'),
     "[horizons] kkt_qr_limit"),
    ("graded mesh cap", PAPER.replace('collocation = "radau"',
                                      'collocation = "radau"\nrefine_max_intervals = 2'),
     "[horizons] refine_max_intervals"),
    ("repeated edge", PAPER.replace('kind = "grid"\nrows = 3\ncols = 3',
                                    'kind = "edges"\nn = 9\nedges = [[1, 2], [2, 1]]'), "[graph] edges"),
    ("codesign solver", PAPER.replace("max_size = 112", 'max_size = 112\ncodesign_solver = "mosek"'),
     "[lmi] codesign_solver"),
    ("lmi solver", PAPER.replace("max_size = 112", 'max_size = 112\nlmi_solver = "sdpt3"'),
     "[lmi] lmi_solver"),
    ("reference", PAPER.replace("p_centralized = 3.3", 'p_centralized = "3.3"'),
     "[reference] p_centralized"),
    ("split chain budget", PAPER.replace("max_size = 112", "max_size = 112\nsplit_chain_seconds = 0"),
     "[lmi] split_chain_seconds"),
    ("split chain links", PAPER.replace("max_size = 112", "max_size = 112\nsplit_chain_links = 0"),
     "[lmi] split_chain_links"),
    ("co-design work", PAPER.replace("max_size = 112", "max_size = 112\ncodesign_gflop = -1"),
     "[lmi] codesign_gflop"),
    ("chain links", PAPER.replace("max_size = 112", "max_size = 112\nchain_links = 0"),
     "[lmi] chain_links"),
]


@pytest.mark.parametrize("label, text, key", BAD_CASES, ids=[c[0] for c in BAD_CASES])
def test_bad_input_one_line_exit_2_nothing_written(tmp_path, label, text, key):
    p = _bad(tmp_path, text)
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "scenarios.cli", "run", str(p), "--out", str(out)],
                          capture_output=True, text=True)
    assert proc.returncode == 2, proc.stderr
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert str(p) in lines[0] and key in lines[0]
    assert "Traceback" not in proc.stderr
    assert not out.exists()
    assert list(tmp_path.iterdir()) == [p]


def test_missing_file(tmp_path, capsys):
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "nope.toml" in err and len(err.strip().splitlines()) == 1


def test_run_failing_assumption_still_reports(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "paper_3x3_wrong_a", "--out", str(out), "--quiet",
                 "--sections", "core"]) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["assumptions"]["pattern_equilibrium"]["holds"] is False
    assert res["centralized"]["status"] == "not_applicable"
    assert "Assumption 2" in res["centralized"]["reason"]
    assert res["riccati"]["relative_residual"] <= 1e-10


def test_end_to_end_small_scenario(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "path_5", "--out", str(out), "--quiet",
                 "--sections", "core,observer,chi"]) == 0
    res = json.loads((out / "results.json").read_text())
    for k in ("connected", "pattern_equilibrium", "controllable", "observable",
              "leader_graph_connected"):
        assert res["assumptions"][k]["holds"] is True
    assert res["riccati"]["relative_residual"] <= 1e-10
    c = res["centralized"]
    assert c["cost_simulated"] == pytest.approx(c["cost_analytic"], rel=1e-9)
    assert c["p_simulated"] == pytest.approx(c["p_predicted"], rel=1e-8)
    d = res["distributed"]
    assert d["estimation_error_final"] <= 1e-8
    assert d["p_simulated"] == pytest.approx(d["p_predicted"], rel=1e-6)
    assert res["chi"]["certified"]["lmi_fixed_T"] is True


def test_split_leaders_no_observer(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "stripes_7x7_split_leaders", "--out", str(out), "--quiet",
                 "--sections", "core,observer,chi"]) == 0
    res = json.loads((out / "results.json").read_text())
    assert res["assumptions"]["leader_graph_connected"]["holds"] is False
    assert res["observer"]["status"] == "not_applicable"
    assert "Assumption 5" in res["distributed"]["reason"]
    assert res["chi"]["status"] == "not_applicable"


def test_report_carries_results_numbers(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "path_5", "--out", str(out), "--quiet",
                 "--sections", "core,observer,chi"]) == 0
    res = json.loads((out / "results.json").read_text())
    md = (out / "report.md").read_text()
    html_text = (out / "report.html").read_text()
    assert f"{res['centralized']['p_predicted']:.10g}" in md
    d = res["distributed"]
    assert fmt_to_accuracy(d["p_predicted"], d["prediction_relative_accuracy"]) in md
    assert f"{res['chi']['closed_form_fixed_T']:.6g}" in md
    assert html_text.count("data:image/png;base64,") >= 4
    for name in ("graph_pattern.png", "centralized.png", "distributed.png", "estimation_errors.png"):
        assert (out / name).stat().st_size > 1000


def test_report_of_failing_assumption_says_which(tmp_path):
    out = tmp_path / "o"
    assert main(["run", "paper_3x3_wrong_a", "--out", str(out), "--quiet",
                 "--sections", "core,observer"]) == 0
    md = (out / "report.md").read_text()
    assert "| pattern_equilibrium | no |" in md
    assert "Assumption 2" in md


def test_certified_chi_reruns_converge(tmp_path):
    """Every certified rung of the chi ladder drives the distributed loop to Theorem 3's limit."""
    out = tmp_path / "o"
    assert main(["run", "path_5", "--out", str(out), "--quiet", "--no-report",
                 "--sections", "core,observer,chi"]) == 0
    chi = json.loads((out / "results.json").read_text())["chi"]
    certified = [k for k, v in chi["certified"].items() if v]
    assert certified and set(chi["rerun"]) == set(certified)
    assert all(r["converges"] for r in chi["rerun"].values())


SINGLE_LEADER = """
name = "single_leader"
[graph]
kind = "path"
n = 3
[pattern]
alpha = [1, 1, -1]
[system]
a = 2.0
leaders = [1]
[initial]
x0 = [1.0, -2.0, 0.5]
z0 = [0.3]
[observer]
chi = "paper"
seed = 1
"""


def test_single_leader_has_no_chi_condition(tmp_path):
    # m = 1: L_1 = 0, so W does not depend on chi and (16) divides by lambda_2 = 0
    f = tmp_path / "s.toml"
    f.write_text(SINGLE_LEADER)
    out = tmp_path / "o"
    assert main(["run", str(f), "--out", str(out), "--quiet",
                 "--sections", "core,observer,chi"]) == 0
    res = json.loads((out / "results.json").read_text())
    assert all(d["holds"] for d in res["assumptions"].values())
    o, d = res["observer"], res["distributed"]
    assert o["status"] == "ok" and o["chi_used"] == 0.0 and o["chi_paper_bound"] is None
    assert o["exact_threshold"] == 0.0
    assert d["estimation_error_final"] <= 1e-8
    assert d["p_simulated"] == pytest.approx(d["p_predicted"], rel=1e-8)
    assert res["chi"]["status"] == "not_applicable"
    # the schema's keys stay present, each None
    assert res["chi"]["certified"]["codesign_per_leader"] is None
    assert res["chi"]["exact_threshold"] is None and res["chi"]["lambda2"] == 0.0


def test_collocation_ladder_capped(tmp_path):
    text = (Path(__file__).parents[1] / "scenarios" / "files" / "path_5.toml").read_text()
    text = text.replace("Tf = [1.0, 2.0, 4.0, 8.0, 16.0]", "Tf = [4.0]\ncollocation_max_intervals = 16")
    text = text.replace('solvers = ["hpipm", "ipopt"]', 'solvers = ["hpipm"]')
    f = _bad(tmp_path, text, "cap.toml")
    out = tmp_path / "o"
    assert main(["run", str(f), "--out", str(out), "--quiet", "--no-report",
                 "--sections", "core,finite_horizon"]) == 0
    res = json.loads((out / "results.json").read_text())
    opt = res["optimality"]
    row = opt["collocation_orders"][0]
    assert row["intervals"] == [4, 8, 16] and row["capped_at"] == 16   # 80 uncapped
    e = row["relative_errors"]
    assert e[0] > e[1] > e[2]
    # the ladder runs on the recursion; HPIPM (the first plugin) re-solves its coarsest mesh
    assert row["solver"] == "riccati"
    cross = row["cross_check"]
    assert cross["solver"] == "hpipm" and cross["status"] == "solved"
    assert cross["relative_difference"] < 1e-8
    # both Riccati-ODE evaluations are kept, and no shooting optimum lies below J_T
    ref = opt["riccati_ode"][0]
    assert ref["method"] in ("closed_form", "hamiltonian") and ref["relative_spread"] < 1e-9
    assert opt["shooting_not_below_J_T"] is True
    assert {r["solver"] for r in res["finite_horizon"]} >= {"hpipm", "riccati"}


PATH5 = (Path(__file__).parents[1] / "scenarios" / "files" / "path_5.toml").read_text()


def test_a_wall_clock_limit_the_user_sets_is_marked_and_said(tmp_path, capsys):
    """Off by default; set, it stops the chains at once under a clock that leaps a second
    per reading, and both results.json and the summary say which rungs it stopped."""
    from ocp.clock import use_clock
    p = _bad(tmp_path, PATH5 + "\n[lmi]\nchain_seconds = 0.5\n", "timed.toml")
    out = tmp_path / "o"
    ticks = iter(range(10 ** 9))
    with use_clock(lambda: float(next(ticks))):
        assert main(["run", str(p), "--out", str(out), "--quiet", "--no-report",
                     "--sections", "core,observer,chi"]) == 0
    res = json.loads((out / "results.json").read_text())
    stopped = res["chi"]["wall_clock_stopped"]
    assert "chain_fixed_T" in stopped
    assert "stopped by a wall-clock limit" in capsys.readouterr().out
    assert res["chi"]["chain"]["chain_fixed_T"]["wall_clock"] is True


def test_ctrl_c_is_one_line_exit_130_and_nothing_written(tmp_path, capsys, monkeypatch):
    import scenarios.runner

    def interrupted(*_a, **_k):
        raise KeyboardInterrupt
    monkeypatch.setattr(scenarios.runner, "run_scenario", interrupted)
    out = tmp_path / "o"
    assert main(["run", "paper_3x3", "--out", str(out), "--quiet"]) == 130
    err = capsys.readouterr().err
    assert err.strip() == "patternbench: interrupted"
    assert not out.exists() and list(tmp_path.iterdir()) == []


def test_blas_threads_one_per_process_unless_serial():
    import os

    from scenarios.cli import blas_threads, build_parser
    assert blas_threads(build_parser().parse_args(["run", "paper_3x3"])) == 1
    assert blas_threads(build_parser().parse_args(["run", "paper_3x3", "--serial"])) == (
        os.cpu_count() or 1)
    assert blas_threads(build_parser().parse_args(["list"])) == 1


def test_figures_name_what_they_cannot_draw(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["run", "path_5", "--out", str(out), "--quiet", "--no-report",
                 "--sections", "core,observer"]) == 0
    capsys.readouterr()
    assert main(["figures", "path_5", "--out", str(out)]) == 0
    said = capsys.readouterr().out
    for name in ("centralized.png", "pattern_reached.png", "distributed.png",
                 "estimation_errors.png", "horizon_gap.png", "chi_ladder.png"):
        assert name in said and not (out / name).exists()
    assert "--no-report" in said and (out / "graph_pattern.png").exists()


def test_a_run_with_a_local_worker_writes_only_progress_lines_to_stderr(tmp_path):
    """A 4 x 4 stripes grid (m(n+m) = 260) runs its finite-horizon section on a local Dask
    worker: stderr holds the progress lines and nothing else (no dashboard port warning, no
    tracebacks from the cluster's shutdown)."""
    base = (Path(__file__).parents[1] / "scenarios" / "files" / "stripes_grid.toml").read_text()
    p = _bad(tmp_path, base.replace("rows = 5", "rows = 4").replace("cols = 5", "cols = 4"),
             "grid4.toml")
    out = tmp_path / "o"
    proc = subprocess.run([sys.executable, "-m", "scenarios.cli", "run", str(p), "--out",
                           str(out), "--no-report", "--sections", "core,observer,finite_horizon"],
                          capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stderr.splitlines()
    assert any("on a Dask worker" in ln for ln in lines)
    assert all(ln.startswith("  .. ") for ln in lines), proc.stderr


@pytest.mark.parametrize("value, accuracy, text", [
    (-1550031.725561844, 3.7e-3, "-1.6e+06"),      # 0.37 %: two digits
    (-227526.7591552259, 9.2e-8, "-227526.8"),     # seven
    (359.77204299536675, 3.8e-11, "359.772043"),   # ten (the rest are zeros)
    (1.0 / 3.0, None, "0.3333333333"),             # no estimate: ten
    (1.0 / 3.0, 0.5, "0.33")])                     # never fewer than two
def test_digits_follow_the_accuracy(value, accuracy, text):
    assert fmt_to_accuracy(value, accuracy) == text


def test_a_limit_within_its_rounding_is_not_checkable():
    from scenarios.report.claims import THEOREM_RELATIVE_GAP, limit_verdict
    assert limit_verdict(0.1 * THEOREM_RELATIVE_GAP, None) == "holds"
    assert limit_verdict(1e-4, 3.7e-3) == "not checkable"
    assert limit_verdict(1e-4, 1e-8) == "differs"
    assert limit_verdict(1e-4, None) == "differs"
    assert limit_verdict(None, 1.0) == "differs"
