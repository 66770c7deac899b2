"""Studies and leader selection on a local Dask cluster, against direct runs and brute force."""

import csv
import io
import itertools
import json
import os
import time

import numpy as np
import pytest
from threadpoolctl import threadpool_limits

from ocp.leader_selection import leader_objective
from scenarios import ScenarioError, load_scenario
from scenarios.cli import main
from scenarios.records import run_to_dict
from scenarios.results import to_jsonable
from scenarios.runner import run_scenario

STUDY = """name = "r_sweep"
base = "path_5"
sections = ["core"]
[grid]
"system.r" = [0.5, 1.0, 2.0]
"system.a" = [0.0, 7.0]
"""


def test_study_matches_direct_runs_and_resumes(tmp_path, capsys):
    sfile = tmp_path / "s.toml"
    sfile.write_text(STUDY)
    out = tmp_path / "out"
    assert main(["study", str(sfile), "--out", str(out), "--workers", "2", "--quiet"]) == 0
    rows = list(csv.DictReader(io.StringIO((out / "study.csv").read_text())))
    assert [r["point"] for r in rows] == [f"p{i:04d}" for i in range(6)]
    assert list(rows[0])[:4] == ["point", "system.r", "system.a", "status"]
    base = load_scenario("path_5")
    for r in rows:
        data = json.loads(json.dumps(base.raw))
        data["system"]["r"], data["system"]["a"] = float(r["system.r"]), float(r["system.a"])
        from scenarios import parse_scenario
        with threadpool_limits(limits=1):      # as on the workers: results to the last bit
            direct = to_jsonable(run_to_dict(run_scenario(parse_scenario(data, "d.toml"),
                                                          sections=("core",))))
        saved = json.loads((out / "points" / r["point"] / "results.json").read_text())
        for key in ("centralized", "riccati"):
            for k, v in direct[key].items():
                if "seconds" not in k and k != "notes":
                    assert saved[key][k] == v, (r["point"], key, k)
        expected = "ok" if all(d["holds"] for d in direct["assumptions"].values()) else \
            "not_applicable"
        assert r["status"] == expected
    assert {r["status"] for r in rows} == {"ok", "not_applicable"}     # a = 7 breaks Assumption 2
    capsys.readouterr()
    # the same command again skips every finished point
    assert main(["study", str(sfile), "--out", str(out), "--workers", "1"]) == 0
    assert "6 finished point(s) skipped" in capsys.readouterr().err
    # a changed study file is refused, and nothing is mixed
    sfile.write_text(STUDY.replace("2.0]", "3.0]"))
    assert main(["study", str(sfile), "--out", str(out), "--quiet"]) == 2
    assert "study.json" in capsys.readouterr().err
    assert (out / "report.html").read_text().count("<figure>") >= 1


def test_a_bad_point_is_recorded_and_the_study_goes_on(tmp_path):
    sfile = tmp_path / "s.toml"
    sfile.write_text(STUDY.replace('"system.a" = [0.0, 7.0]', '"system.a" = [0.0]')
                     .replace("[0.5, 1.0, 2.0]", "[-1.0, 1.0]"))
    out = tmp_path / "out"
    assert main(["study", str(sfile), "--out", str(out), "--workers", "1", "--quiet"]) == 0
    rows = {r["point"]: r for r in csv.DictReader(io.StringIO((out / "study.csv").read_text()))}
    assert rows["p0000"]["status"] == "failed" and "[system] r" in rows["p0000"]["error"]
    assert rows["p0001"]["status"] == "ok" and rows["p0001"]["centralized.p_predicted"]


def _brute_force(pr, extra, objective):
    """Every leader set with the required nodes and k extra followers, checked here: a
    controllable pair by the rank of the Kalman matrix and a connected leader graph by BFS."""
    A, alpha = pr.A, pr.alpha
    req = [i for i in range(pr.n) if abs((A @ alpha)[i]) > 1e-9]
    adj = pr.graph.adjacency
    followers = [i for i in range(pr.n) if i not in req]

    def valid(s):
        B = np.eye(pr.n)[:, list(s)]
        K = np.hstack([np.linalg.matrix_power(A, j) @ B for j in range(pr.n)])
        if np.linalg.matrix_rank(K, tol=1e-8 * np.linalg.norm(K)) < pr.n:
            return False
        seen, todo = {s[0]}, [s[0]]
        while todo:
            v = todo.pop()
            for w in s:
                if adj[v, w] and w not in seen:
                    seen.add(w)
                    todo.append(w)
        return len(seen) == len(s)

    best = {}
    for k in range(extra + 1):
        vals = []
        for c in itertools.combinations(followers, k):
            s = tuple(sorted(req + list(c)))
            if s and valid(s):
                vals.append((leader_objective(pr, s, objective)[0], s))
        best[k] = min(vals) if vals else None
    return [i + 1 for i in req], best


@pytest.mark.parametrize("objective", ["trace", "norm_P"])
def test_leader_selection_against_brute_force(tmp_path, objective):
    out = tmp_path / objective
    sc = load_scenario("paper_3x3")
    assert main(["leaders", "paper_3x3", "--extra", "2", "--objective", objective, "--out",
                 str(out), "--workers", "2", "--quiet"]) == 0
    res = json.loads((out / "leaders.json").read_text())
    req, best = _brute_force(sc.problem, 2, objective)
    assert res["required"] == req
    for e in res["best"]:
        b = best[e["extra"]]
        if b is None:
            assert e["leaders"] is None and e["reason"]
            continue
        assert e["method"] == "exhaustive" and e["verified"] is True
        assert e["value"] == pytest.approx(b[0], rel=1e-12)
        assert leader_objective(sc.problem, [i - 1 for i in e["leaders"]], objective)[0] == \
            pytest.approx(b[0], rel=1e-12)
    assert res["scenario_leaders"]["leaders"] == sorted(i + 1 for i in sc.problem.leaders)


def test_required_leaders_keyword_follows_the_grid_size():
    """[system] leaders = "required": Assumption 2's nodes plus a connecting path, so every
    size of a stripes grid gets a valid leader set."""
    from scenarios import parse_scenario
    for rows, cols in ((3, 3), (4, 6), (5, 5)):
        data = {"name": "g", "graph": {"kind": "grid", "rows": rows, "cols": cols},
                "pattern": {"kind": "stripes"}, "system": {"a": 4.0, "leaders": "required"},
                "initial": {"seed": 1}}
        pr = parse_scenario(data, "g.toml").problem
        from ocp.assumptions import check_assumptions
        d = check_assumptions(pr)
        assert d["pattern_equilibrium"].holds and d["leader_graph_connected"].holds
        # the outer columns cannot follow (a = 4, degree 3): they are all leaders
        assert {k for k in range(rows)} <= set(pr.leaders)


def test_bundled_studies_load_and_every_size_point_is_a_valid_scenario():
    from importlib import resources

    from ocp.assumptions import check_assumptions
    from scenarios import parse_scenario
    from scenarios.studies import load_study
    root = resources.files("scenarios") / "files" / "studies"
    for f in ("r_sweep.toml", "stripes_sizes.toml"):
        study = load_study(str(root / f))
        assert study.points
        for p in study.points:
            sc = parse_scenario(p.data, p.name)
            if f == "stripes_sizes.toml":    # pattern, leaders and state follow the size
                d = check_assumptions(sc.problem)
                assert d["pattern_equilibrium"].holds and d["leader_graph_connected"].holds
                assert sc.xbar0.size == sc.problem.N


def _ignores_sigint():
    import signal
    return signal.getsignal(signal.SIGINT) == signal.SIG_IGN


def test_sections_on_a_dask_worker_give_the_serial_records():
    """The finite-horizon section on a worker, the per-leader co-design, the rungs' proofs
    and re-runs (the LMI rungs' handed over before the chains) and the observer's bracket
    proof after it: the same records as one process (both pinned to one BLAS thread, so
    the same rounding)."""
    from scenarios.cluster import close_client, dask_client
    sc = load_scenario("path_5")
    with threadpool_limits(limits=1):
        serial = to_jsonable(run_to_dict(run_scenario(sc)))
        client, cluster = dask_client(None, 1)
        try:
            par = to_jsonable(run_to_dict(run_scenario(sc, client=client)))
            # Ctrl-C is the main process's to handle: the local workers ignore SIGINT
            assert all(client.run(_ignores_sigint).values())
        finally:
            close_client(client, cluster)

    def timeless(x):   # wall times differ between any two runs
        if isinstance(x, dict):
            return {k: timeless(v) for k, v in x.items() if not k.startswith("seconds")}
        return [timeless(v) for v in x] if isinstance(x, list) else x

    assert timeless(par) == timeless(serial)


def _hold_the_gil(seconds):
    """libc's sleep through ctypes.PyDLL, which keeps the GIL, as scipy's LAPACK calls do:
    the worker's event loop, and its heartbeat, stop for that long. Returns the pid."""
    import ctypes
    import os
    ctypes.PyDLL(None).sleep(seconds)
    return os.getpid()


def test_a_local_worker_that_holds_the_gil_past_the_worker_ttl_keeps_its_task(capsys):
    """A task that holds the GIL longer than Dask's worker-ttl (here set to 1 s around the
    cluster's start) finishes on the worker that began it: the local scheduler has no
    heartbeat clock. A scheduler that does have one gets a note when connected to."""
    import dask
    from dask.distributed import LocalCluster

    from scenarios.cluster import close_client, dask_client, scheduler_worker_ttl
    with dask.config.set({"distributed.scheduler.worker-ttl": "1s"}):
        client, cluster = dask_client(None, 1)
    try:
        assert scheduler_worker_ttl(client) is None
        (pid,) = client.run(os.getpid).values()
        assert client.submit(_hold_the_gil, 6, pure=False).result() == pid
    finally:
        close_client(client, cluster)
    with dask.config.set({"distributed.scheduler.worker-ttl": "300s"}):
        plain = LocalCluster(n_workers=0, processes=False, dashboard_address=None)
    try:
        client, _ = dask_client(plain.scheduler_address)
        assert scheduler_worker_ttl(client) == 300
        client.close()
    finally:
        plain.close()
    err = capsys.readouterr().err
    assert "worker-ttl" in err and plain.scheduler_address in err


def _die_once(flag):
    """Kill this worker process the first time (``flag`` absent), return its pid after."""
    import signal
    if not flag.exists():
        flag.touch()
        os.kill(os.getpid(), signal.SIGKILL)
    return os.getpid()


def test_a_local_worker_that_dies_is_reported_once_on_stderr(tmp_path, capfd):
    """A local worker killed by a signal: its nanny restarts it, the task is sent again and
    finishes, and one line on stderr names the signal. Closing the cluster, which ends its
    workers too, adds no line."""
    from scenarios.cluster import close_client, dask_client
    client, cluster = dask_client(None, 1)
    try:
        (first,) = client.run(os.getpid).values()
        assert client.submit(_die_once, tmp_path / "died", pure=False).result() != first
    finally:
        close_client(client, cluster)
    lines = [ln for ln in capfd.readouterr().err.splitlines() if "worker died" in ln]
    assert len(lines) == 1 and "killed by signal 9" in lines[0], lines


def _wait_for(path, seconds=120.0):
    t0 = time.monotonic()
    while not path.exists():
        assert time.monotonic() - t0 < seconds, f"{path} did not appear"
        time.sleep(0.05)


def test_a_claimable_task_runs_where_it_is_begun_first(tmp_path):
    """The runner's claimable task (an end of the bracket proof, a rung): taken over by this
    process while the worker is busy with something else, left to the worker once it has
    begun it."""
    import os

    from scenarios.cluster import close_client, dask_client
    from scenarios.executor import Claimable as _Claimable, ClaimingFuture as _ClaimingFuture

    def wait_then_pid(begun, release):     # pickled by value for the worker
        begun.touch()
        while release is not None and not release.exists():
            time.sleep(0.05)
        return os.getpid()

    client, cluster = dask_client(None, 1)
    try:
        busy = client.submit(wait_then_pid, tmp_path / "busy", tmp_path / "go", pure=False)
        _wait_for(tmp_path / "busy")
        here = _Claimable(client, wait_then_pid, (tmp_path / "a", None), -1)
        here.claim()                              # the worker is busy: it runs here
        assert here.result() == os.getpid()
        (tmp_path / "go").touch()
        assert busy.result() != os.getpid()
        there = _Claimable(client, wait_then_pid, (tmp_path / "b", tmp_path / "go2"), -1)
        _wait_for(tmp_path / "b")                 # the worker has begun it
        there.claim()
        (tmp_path / "go2").touch()
        assert there.result() not in (None, os.getpid())
        # a rung this process waits for while the worker is busy: it runs the rung itself
        busy = client.submit(wait_then_pid, tmp_path / "busy2", tmp_path / "go3", pure=False)
        _wait_for(tmp_path / "busy2")
        rung = _ClaimingFuture(_Claimable(client, wait_then_pid, (tmp_path / "c", None), 0),
                               [])
        assert rung.result() == os.getpid()
        (tmp_path / "go3").touch()
        assert busy.result() != os.getpid()
    finally:
        close_client(client, cluster)


def test_a_waiting_process_claims_the_tasks_the_worker_would_take_next_while_it_waits():
    """Where the task waited for has begun elsewhere, this process claims the tasks the
    worker has not begun, one at a time: the highest Dask priority first (the ladder's rungs
    before the bracket proof), in the order submitted within a priority, and none once the
    task waited for is done."""
    from scenarios.executor import ClaimingFuture as _ClaimingFuture

    claimed = []

    class Task:
        def __init__(self, name, priority, begun=False, done_after=None):
            self.name, self.priority, self.begun = name, priority, begun
            self.done_after = done_after

        def done(self):
            return self.done_after is not None and len(claimed) >= self.done_after

        def claim(self):
            if self.begun:
                return False
            claimed.append(self.name)
            self.begun = True
            return True

        def result(self):
            return self.name

    # done once this process has claimed two tasks
    waited = Task("consensus", 0, begun=True, done_after=2)
    tasks = [Task("bracket lo", -1), Task("bracket hi", -1), waited, Task("per leader", 0),
             Task("proof", 0)]
    assert _ClaimingFuture(waited, tasks).result() == "consensus"
    assert claimed == ["per leader", "proof"]
    waited.done_after = 3
    _ClaimingFuture(waited, tasks).result()
    assert claimed == ["per leader", "proof", "bracket lo"]
    _ClaimingFuture(waited, tasks).result()       # done: nothing more is claimed
    assert claimed == ["per leader", "proof", "bracket lo"]


def _fake_study(grid):
    from types import SimpleNamespace
    n = int(np.prod([len(v) for v in grid.values()]))
    return SimpleNamespace(name="s", base="path_5", sections=("core",), grid=grid,
                           points=[None] * n, zipped=())


def test_study_report_draws_grids_as_heat_maps_and_sweeps_as_one_line_per_field():
    from scenarios.report import render_study_html, study_figures
    grid = {"system.r": [0.5, 1.0], "system.a": [0.0, 7.0]}
    rows = []
    for i, (r, a) in enumerate(itertools.product(*grid.values())):
        status = ("ok", "ok", "failed", "not_applicable")[i]
        rows.append({"point": f"p{i:04d}", "system.r": r, "system.a": a, "status": status,
                     "error": "boom" if status == "failed" else "",
                     "riccati.norm_P": 10.0 ** (3 * i) if status == "ok" else "",
                     "seconds": 0.1 + i})
    figs = study_figures(_fake_study(grid), rows)
    assert [t for t, _ in figs] == ["riccati.norm_P over system.r and system.a",
                                    "seconds over system.r and system.a"]
    page = render_study_html(_fake_study(grid), rows)
    assert "class='sortable'" in page and "<script>" in page
    assert "2 ok, 1 failed, 1 not applicable" in page
    sweep = {"system.r": [0.5, 1.0, 2.0]}
    figs = study_figures(_fake_study(sweep), [dict(r, **{"system.r": x}) for r, x in
                                              zip(rows, sweep["system.r"])])
    assert [t for t, _ in figs] == ["every field against system.r"]


def test_a_zip_table_sweeps_its_keys_together_and_names_a_bad_one(tmp_path):
    from scenarios.studies import load_study
    f = tmp_path / "z.toml"
    f.write_text('name = "z"\nbase = "stripes_grid"\n[grid]\n"system.r" = [1.0, 2.0]\n'
                 '[zip]\n"graph.rows" = [3, 4, 5]\n"graph.cols" = [3, 4, 5]\n')
    st = load_study(f)
    assert st.zipped == ("graph.rows", "graph.cols") and len(st.points) == 6
    assert [(p.values["graph.rows"], p.values["graph.cols"]) for p in st.points[:3]] == [
        (3, 3), (4, 4), (5, 5)]
    assert {p.values["system.r"] for p in st.points} == {1.0, 2.0}
    for body, key in (('[zip]\n"graph.rows" = [3, 4]\n"graph.cols" = [3]\n', "[zip]"),
                      ('[grid]\n"graph.rows" = [3]\n[zip]\n"graph.rows" = [4]\n',
                       "[zip] graph.rows"),
                      ('[zip]\n"rows" = [3]\n', "[zip] rows"),
                      ('[grid]\n"system.rr" = [1.0]\n', "[grid] system.rr"),
                      ('[zip]\n"graphs.rows" = [3]\n', "[zip] graphs.rows")):
        f.write_text('name = "z"\nbase = "stripes_grid"\n' + body)
        with pytest.raises(ScenarioError) as e:
            load_study(f)
        assert key in str(e.value)


def test_growth_exponents_recover_a_constructed_power_law():
    from scenarios.studies import growth_exponents
    ns = [9, 16, 25, 36, 49]
    rows = [{"status": "ok", "graph.n": n, "riccati.norm_P": 3.0 * n ** 1.5,
             "observer.exact_threshold": 2.0 * n ** 4} for n in ns]
    rows.append({"status": "failed", "graph.n": 64, "riccati.norm_P": 1.0})   # not fitted
    rows.append({"status": "ok", "graph.n": 81, "observer.exact_threshold": ""})
    g = growth_exponents(rows)
    assert g["riccati.norm_P"]["exponent"] == pytest.approx(1.5, rel=1e-12)
    assert g["riccati.norm_P"]["prefactor"] == pytest.approx(3.0, rel=1e-12)
    assert g["riccati.norm_P"]["points"] == 5 and g["riccati.norm_P"]["n"] == [9, 49]
    assert g["observer.exact_threshold"]["exponent"] == pytest.approx(4.0, rel=1e-12)
    assert "chi.lmi_fixed_T" not in g                       # no values: no fit


def test_a_size_sweep_is_drawn_against_n_with_its_growth_table():
    from types import SimpleNamespace

    from scenarios.report import render_study_html, study_figures
    grid = {"graph.rows": [3, 4, 5], "graph.cols": [3, 4, 5]}
    st = SimpleNamespace(name="s", base="stripes_grid", sections=("core",), grid=grid,
                         points=[None] * 3, zipped=tuple(grid))
    rows = [{"point": f"p{i:04d}", "graph.rows": k, "graph.cols": k, "status": "ok",
             "error": "", "graph.n": k * k, "riccati.norm_P": float(k ** 3), "seconds": 1.0}
            for i, k in enumerate((3, 4, 5))]
    assert [t for t, _ in study_figures(st, rows)] == ["every field against graph.n"]
    growth = {"riccati.norm_P": {"exponent": 1.5, "prefactor": 1.0, "points": 3, "n": [9, 25],
                                 "log_residual": 0.0}}
    page = render_study_html(st, rows, growth)
    assert "Growth with n" in page and "<td>1.500</td>" in page


def test_a_misspelt_study_key_is_one_line_exit_2_and_nothing_runs(tmp_path, capsys):
    from scenarios.cli import main
    sfile = tmp_path / "s.toml"
    sfile.write_text('name = "typo"\nbase = "paper_3x3"\n[grid]\n"system.rr" = [1.0, 2.0]\n')
    out = tmp_path / "out"
    assert main(["study", str(sfile), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "[grid] system.rr" in err[0] and "a, leaders, r" in err[0]
    assert not out.exists()


def test_heat_map_numbers_contrast_with_their_cells():
    """Every viridis cell's number is drawn in the colour of higher WCAG contrast, at least
    4.5:1 (the contrast of the better of black and white is never below sqrt(21))."""
    import matplotlib
    from scenarios.report.study_report import cell_text_colour

    def luminance(rgb):
        lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgb]
        return 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]

    cmap = matplotlib.colormaps["viridis"]
    for x in np.linspace(0.0, 1.0, 257):
        rgba = cmap(x)
        bg = luminance(rgba[:3])
        text = 1.0 if cell_text_colour(rgba) == "white" else 0.0
        hi, lo = max(bg, text), min(bg, text)
        assert (hi + 0.05) / (lo + 0.05) >= 4.5, (x, rgba)
