"""Every scenario runs to an end: exit 0 with every section present (computed, or not
applicable / failed with its reason), or exit 2 with one line on stderr and nothing written;
never a traceback, an exit 1 from an exception, or a hang."""

import json
import math
import os
import subprocess
import sys

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from scenarios.cli import main

BUDGET = 60.0          # seconds per run, graphs of up to 10 nodes, sections core, observer, chi
SECTIONS = "core,observer,chi"


def _toml_value(v):
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_toml_value(x) for x in v) + "]"
    return str(v)


def write_scenario(path, data):
    lines = [f"{k} = {_toml_value(v)}" for k, v in data.items() if not isinstance(v, dict)]
    for table, body in data.items():
        if isinstance(body, dict):
            lines.append(f"[{table}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in body.items()]
    path.write_text("\n".join(lines) + "\n")
    return path


def scenario(n, edges, alpha, a, leaders, r=1.0, seed=3):
    return {"name": "robust", "graph": {"kind": "edges", "n": n, "edges": edges},
            "pattern": {"alpha": alpha}, "system": {"a": a, "r": r, "leaders": leaders},
            "initial": {"seed": seed}, "observer": {"chi": "threshold", "seed": 4}}


def equilibrium_leaders(n, edges, alpha, a):
    """Nodes that cannot rest on the pattern with this a (Assumption 2 needs them as leaders)."""
    adj = np.zeros((n, n))
    for i, j in edges:
        adj[i - 1, j - 1] = adj[j - 1, i - 1] = 1
    al = np.asarray(alpha, float)
    need = adj.sum(1) - al * (adj @ al)
    return [i + 1 for i in range(n) if need[i] != a]


def run_cli(path, out, *extra):
    env = {**os.environ, "MPLBACKEND": "Agg"}
    try:
        p = subprocess.run([sys.executable, "-m", "scenarios.cli", "run", str(path), "--out",
                            str(out), "--no-report", "--quiet", "--sections", SECTIONS, *extra],
                           capture_output=True, text=True, timeout=BUDGET, env=env)
    except subprocess.TimeoutExpired:
        pytest.fail(f"patternbench run {path.name} did not end within {BUDGET:.0f} s")
    return p


def assert_contract(p, out):
    assert "Traceback" not in p.stderr, p.stderr
    assert p.returncode in (0, 2), (p.returncode, p.stderr[-2000:])
    if p.returncode == 2:
        lines = [ln for ln in p.stderr.splitlines() if ln.strip()]
        assert len(lines) == 1 and lines[0].startswith("patternbench: "), p.stderr
        assert not out.exists()
        return None
    res = json.loads((out / "results.json").read_text())
    for key in ("riccati", "centralized", "observer", "distributed", "chi"):
        sec = res[key]
        status = sec.get("status", "ok")
        assert status in ("ok", "optimal", "inaccurate", "failed", "not_applicable"), (key, status)
        if status in ("not_applicable", "failed"):
            assert sec.get("reason"), (key, sec)
    assert_values(res)
    return res


def _close(a, b, rtol):
    return abs(a - b) <= rtol * max(abs(a), abs(b), 1e-300)


def assert_values(res):
    """What a numerical regression would change, each against a second computation: P-'s
    residual; Theorem 1 against the modal simulation and the block exponential; Theorem 3
    against its simulation; the chi ladder's order and every certified chi of the paper's
    T at or above the exact threshold (both sufficient conditions for a Hurwitz W(chi))."""
    ric, c, o, d, chi = (res[k] for k in ("riccati", "centralized", "observer", "distributed",
                                          "chi"))
    if ric["status"] == "optimal":
        assert ric["relative_residual"] <= 1e-10, ric
    if all(a["holds"] for a in res["assumptions"].values()):
        assert ric["status"] == "optimal", ric["message"]
        assert c["status"] == "ok", c["reason"]
    if c["status"] == "ok":
        x = c["cross_check"]
        assert x["status"] == "ok" and x["matrix_products"] <= 61, x
        # the two simulations agree at the horizon; where it let the loop settle, with J_inf
        # and Theorem 1's limit
        assert _close(c["cost_simulated_expm"], c["cost_simulated"], 1e-7), c
        assert _close(c["p_simulated_expm"], c["p_simulated"], 1e-7), c
        if c["slowest_rate"] * c["t_final"] >= 30:
            scale = max(abs(c["cost_analytic"]), 1e-12)
            assert abs(c["cost_simulated"] - c["cost_analytic"]) <= 1e-6 * scale, c
            if c["zero_modes"] == 1:
                assert _close(c["p_simulated"], c["p_predicted"], 1e-6), c
    if d["status"] == "ok":
        assert d["spectral_abscissa_error"] < 0 and d["estimation_error_final"] < 1, d
        if d["spectral_abscissa_error"] * d["t_final"] <= -30:   # the horizon let it settle
            assert d["estimation_error_final"] <= 1e-6, d
            assert d["relative_gap"] <= max(1e-6, 100 * d["prediction_relative_accuracy"]), d
    if o["status"] == "ok" and o["exact_threshold"] is not None and o["chi_paper_bound"]:
        band = 1 + (o["threshold_rounding_band"] or 0.0) + 1e-6
        assert o["exact_threshold"] <= o["chi_paper_bound"] * band, o   # (16) is sufficient
    if chi.get("status") != "not_applicable" and chi.get("exact_threshold") is not None:
        thr, band = chi["exact_threshold"], (o["threshold_rounding_band"] or 0.0) + 1e-6
        for k in ("lmi_schur", "lmi_fixed_T", "chain_fixed_T"):
            if chi["certified"][k]:
                assert chi[k] >= thr * (1 - band), (k, chi[k], thr)
        if chi["lmi_schur"] is not None and chi["paper_bound"] is not None:
            assert _close(chi["lmi_schur"], chi["paper_bound"], 1e-5)      # (15) = (16)
        if chi["lmi_fixed_T"] is not None and chi["closed_form_fixed_T"] is not None:
            assert _close(chi["lmi_fixed_T"], chi["closed_form_fixed_T"], 1e-5)
            assert chi["closed_form_fixed_T"] <= chi["paper_bound"] * (1 + 1e-9)


# ---------------------------------------------------------------- disconnected graphs
def test_disconnected_graph_with_a_leader_in_every_component(tmp_path):
    data = scenario(4, [[1, 2], [3, 4]], [1, -1, 1, -1], 2.0, [1, 3])
    data["initial"] = {"x0": [1.0, 2.0, 3.0, 4.0], "z0": [0.5, -0.5]}
    p = run_cli(write_scenario(tmp_path / "d.toml", data), tmp_path / "out")
    res = assert_contract(p, tmp_path / "out")
    assert res["assumptions"]["connected"]["holds"] is False
    assert "Lemma 1" in res["assumptions"]["connected"]["detail"]
    c = res["centralized"]
    assert c["zero_modes"] == 2
    # the limit is the projection onto the two zero modes: the modal simulation reaches it,
    # and it is not a point of the pattern ray (the components settle at different levels)
    x_lim = np.array(c["x_limit_predicted"])
    assert c["limit_pattern_residual"] > 0.1
    assert abs(c["p_simulated"] - c["p_predicted"]) <= 1e-8 * abs(c["p_predicted"])
    assert np.all(np.abs(np.abs(x_lim[:2]) - abs(x_lim[0])) < 1e-9 * np.abs(x_lim).max())
    assert res["observer"]["status"] == "not_applicable" and res["chi"]["status"] == "not_applicable"


def test_disconnected_graph_with_a_leaderless_component(tmp_path):
    # component {3, 4} has no leader: (A, B) is not controllable there
    data = scenario(4, [[1, 2], [3, 4]], [1, -1, 1, -1], 2.0, [1])
    assert_contract(run_cli(write_scenario(tmp_path / "d.toml", data), tmp_path / "out"),
                    tmp_path / "out")


def test_isolated_node(tmp_path):
    data = scenario(4, [[1, 2], [2, 3]], [1, -1, 1, 1], 0.0, [1, 2, 3, 4])
    res = assert_contract(run_cli(write_scenario(tmp_path / "d.toml", data), tmp_path / "out"),
                          tmp_path / "out")
    assert res is not None and res["assumptions"]["connected"]["holds"] is False


# ---------------------------------------------------------------- leader sets and weights
@pytest.mark.parametrize("leaders", [[5], [1, 2, 3, 4, 5]], ids=["single", "every node"])
def test_single_leader_and_every_node_a_leader(tmp_path, leaders):
    data = scenario(5, [[1, 2], [2, 3], [3, 4], [4, 5]], [1, 1, 1, 1, -1], 0.0, leaders)
    res = assert_contract(run_cli(write_scenario(tmp_path / "s.toml", data), tmp_path / "out"),
                          tmp_path / "out")
    assert res is not None


@pytest.mark.parametrize("r, a", [(1e-6, 0.0), (1e6, 0.0), (1.0, 1e-3), (1.0, 50.0)],
                         ids=["r=1e-6", "r=1e6", "a=1e-3", "a=50"])
def test_extreme_weights(tmp_path, r, a):
    edges = [[1, 2], [2, 3], [3, 4], [4, 5], [1, 3]]
    alpha = [1, 1, -1, -1, 1]
    leaders = equilibrium_leaders(5, edges, alpha, a) or [1]
    data = scenario(5, edges, alpha, a, leaders, r=r)
    assert_contract(run_cli(write_scenario(tmp_path / "w.toml", data), tmp_path / "out"),
                    tmp_path / "out")


# ---------------------------------------------------------------- input errors: exit 2
BAD = {
    "duplicate edge": dict(edges=[[1, 2], [2, 1], [2, 3]]),
    "self-loop": dict(edges=[[1, 2], [2, 2], [2, 3]]),
    "edge out of range": dict(edges=[[1, 2], [2, 9]]),
    "nan in a": dict(a=float("nan")),
    "inf in r": dict(r=float("inf")),
    "nan in x0": dict(x0=[float("nan"), 1.0, 2.0]),
    "inf in alpha": dict(alpha=[1, float("inf"), 1]),
    "empty leaders": dict(leaders=[]),
    "non-integer leader": dict(leaders=[1.5]),
    "string leader": dict(leaders=["1"]),
    "r zero": dict(r=0.0),
    "r negative": dict(r=-2.0),
}


@pytest.mark.parametrize("case", list(BAD), ids=list(BAD))
def test_bad_input_exits_2_with_one_line(tmp_path, capsys, case):
    kw = {"edges": [[1, 2], [2, 3]], "alpha": [1, 1, -1], "a": 0.0, "leaders": [2, 3], "r": 1.0}
    kw.update({k: v for k, v in BAD[case].items() if k in kw})
    data = scenario(3, kw["edges"], kw["alpha"], kw["a"], kw["leaders"], kw["r"])
    if "x0" in BAD[case]:
        data["initial"] = {"x0": BAD[case]["x0"], "z0": [0.0, 0.0]}
    path = write_scenario(tmp_path / "bad.toml", data)
    out = tmp_path / "out"
    for argv in (["run", str(path), "--out", str(out), "--no-report"], ["check", str(path)]):
        assert main(argv) == 2
        err = capsys.readouterr().err.strip().splitlines()
        assert len(err) == 1 and "bad.toml" in err[0], err
        assert not out.exists()


# ---------------------------------------------------------------- property test
@st.composite
def hostile_scenarios(draw):
    n = draw(st.integers(3, 10))
    kind = draw(st.sampled_from(["connected", "disconnected", "isolated"]))
    if kind == "connected":
        parents = [draw(st.integers(1, k - 1)) for k in range(2, n + 1)]
        edges = {(p, k) for k, p in zip(range(2, n + 1), parents)}
    else:
        cut = draw(st.integers(2, n - 1))
        edges = {(k, k + 1) for k in range(1, n) if k != cut}
        if kind == "isolated":
            edges = {e for e in edges if n not in e}
    extra = draw(st.lists(st.tuples(st.integers(1, n), st.integers(1, n)), max_size=n))
    if kind == "connected":
        edges |= {(min(i, j), max(i, j)) for i, j in extra if i != j}
    edges = sorted([list(e) for e in edges])
    alpha = draw(st.lists(st.sampled_from([-1, 1]), min_size=n, max_size=n))
    a = draw(st.sampled_from([0.0, 1.0, 2.0, 3.0, 4.0, 1e-3, 50.0]))
    mode = draw(st.sampled_from(["equilibrium", "random", "single", "all"]))
    if mode == "equilibrium":
        leaders = equilibrium_leaders(n, edges, alpha, a) or [1]
    elif mode == "random":
        leaders = sorted(set(draw(st.lists(st.integers(1, n), min_size=1, max_size=n))))
    elif mode == "single":
        leaders = [draw(st.integers(1, n))]
    else:
        leaders = list(range(1, n + 1))
    r = draw(st.sampled_from([1e-6, 1e-2, 1.0, 1e2, 1e6]))
    return scenario(n, edges, alpha, a, leaders, r=r, seed=draw(st.integers(0, 99)))


@settings(max_examples=12, deadline=None, derandomize=True,
          suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow])
@given(hostile_scenarios())
def test_any_generated_scenario_runs_to_an_end(tmp_path_factory, data):
    folder = tmp_path_factory.mktemp("hostile")
    path = write_scenario(folder / "h.toml", data)
    assert_contract(run_cli(path, folder / "out"), folder / "out")


def test_a_loop_that_does_not_settle_is_not_simulated(tmp_path):
    """alpha = 1 on a path with a = 2, every node a leader: [alpha; 0] is an unobservable mode
    of (Abar, Qbar) at eigenvalue a > 0, which P- (the smallest PSD solution) leaves alone."""
    data = scenario(3, [[1, 2], [2, 3]], [1, 1, 1], 2.0, [1, 2, 3])
    res = assert_contract(run_cli(write_scenario(tmp_path / "u.toml", data), tmp_path / "out"),
                          tmp_path / "out")
    c = res["centralized"]
    assert c["status"] == "not_applicable" and "does not settle" in c["reason"]
    assert res["riccati"]["unique_psd"] is False
    # the growing eigenvalue is exactly a (closed form), the loop's slowest "rate" is -a
    assert max(w[0] for w in c["eigenvalues"]) == pytest.approx(2.0, rel=1e-9)
    assert res["observer"]["status"] == "not_applicable"


def test_check_compare_and_figures_follow_the_contract(tmp_path, capsys):
    data = scenario(4, [[1, 2], [3, 4]], [1, -1, 1, -1], 2.0, [1, 3])
    data["horizons"] = {"Tf": [1.0, 2.0], "intervals_per_unit": 5, "solvers": ["riccati"]}
    path = write_scenario(tmp_path / "d.toml", data)
    out = tmp_path / "out"
    assert main(["check", str(path)]) == 1                      # assumptions fail: exit 1
    assert main(["compare", str(path), "--quiet"]) == 0
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert main(["figures", str(path), "--out", str(out)]) == 0  # redrawn from results.json
    assert (out / "report.html").exists()
    capsys.readouterr()
    (out / "results.json").write_text("{not json")
    assert main(["figures", str(path), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "results.json" in err[0]
    (out / "results.json").write_text('{"scenario": "robust"}')
    assert main(["figures", str(path), "--out", str(out)]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1
