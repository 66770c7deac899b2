"""Report: figures (matplotlib, PNG) and report.md / report.html beside results.json.

Every figure is drawn from numbers the runner computed; the tables carry the
values of results.json verbatim (formatted), so a reader can cross-check.
"""

import base64
import html
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from ocp.simulation import simulate_centralized  # noqa: E402

from .results import fmt_value  # noqa: E402

__all__ = ["make_figures", "claims_table", "render_markdown", "render_html"]


_fmt = fmt_value


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def trajectories(sc, res, ctx):
    """Arrays the figures need (saved as trajectories.npz so ``figures`` need not recompute)."""
    pr = sc.problem
    out = {}
    c = res.get("centralized", {})
    ric, cl = ctx.get("riccati"), ctx.get("closed_loop")
    if cl is not None and c.get("status") == "ok":
        T = min(c["t_final"], 15 / cl.slowest_rate)
        tr = simulate_centralized(pr, ric.P, sc.xbar0, T, n_points=600, method="eig")
        out["central_t"], out["central_x"] = tr.t, tr.x
    oc = ctx.get("observer")
    if oc is not None and res.get("distributed", {}).get("status") == "ok":
        out["dist_t"], out["dist_xbar"], out["dist_errors"] = oc["t"], oc["xbar"], oc["errors"]
        out["dist_chi"] = np.array(oc["chi"])
    return out


def _trajectory_png(t, X, n, p, title):
    """Agent states against time with the predicted limits +-p dashed."""
    fig, ax = plt.subplots(figsize=(6, 4))
    for k in range(n):
        ax.plot(t, X[:, k], lw=1, label=f"agent {k + 1}" if n <= 10 else
                ("agents 1..n" if k == 0 else None))
    ax.axhline(p, color="k", ls="--", lw=1, label="predicted limits +-p")
    ax.axhline(-p, color="k", ls="--", lw=1)
    ax.legend(fontsize=7, ncol=2, loc="best")
    ax.set_xlabel("time t (dimensionless, as in the paper)")
    ax.set_ylabel("agent state x_i(t) (state units)")
    ax.set_title(title)
    return _png(fig)


def make_figures(sc, res, traj):
    """Returns a list of (filename, caption, png bytes), from results and saved trajectories."""
    pr = sc.problem
    figs = []
    # 1. graph with leaders and target pattern (a heat map for grids, as the paper's Fig. 5)
    fig, ax = plt.subplots(figsize=(5, 4))
    leaders = set(pr.leaders)
    if pr.graph.kind == "grid":
        rows_, cols_ = pr.graph.shape
        img = pr.alpha.reshape(cols_, rows_).T          # column-major numbering
        ax.imshow(img, cmap=matplotlib.colors.ListedColormap(["gold", "tab:blue"]), vmin=-1, vmax=1)
        for k in range(pr.n):
            r_, c_ = k % rows_, k // rows_
            ax.text(c_, r_, str(k + 1), ha="center", va="center", fontsize=9)
            if k in leaders:
                ax.add_patch(plt.Rectangle((c_ - 0.45, r_ - 0.45), 0.9, 0.9, fill=False,
                                           edgecolor="red", lw=2.5))
        ax.set_xticks(range(cols_), [str(k + 1) for k in range(cols_)])
        ax.set_yticks(range(rows_), [str(k + 1) for k in range(rows_)])
        ax.set_xlabel("grid column")
        ax.set_ylabel("grid row")
    else:
        pos = pr.graph.positions()
        for i, j in pr.graph.edges:
            ax.plot([pos[i][1], pos[j][1]], [-pos[i][0], -pos[j][0]], color="0.7", lw=1, zorder=1)
        for k in range(pr.n):
            ax.scatter(pos[k][1], -pos[k][0], s=500, c="tab:blue" if pr.alpha[k] > 0 else "gold",
                       edgecolors="red" if k in leaders else "k",
                       linewidths=3 if k in leaders else 1, zorder=2)
            ax.annotate(str(k + 1), (pos[k][1], -pos[k][0]), ha="center", va="center",
                        fontsize=9, zorder=3)
        ax.set_xticks([])
        ax.set_yticks([])
        ax.set_aspect("equal")
    ax.set_title("target pattern: blue = +1, yellow = -1; red = leader")
    figs.append(("graph_pattern.png", "The graph with its leaders (red frames or rings) and the target "
                 "pattern alpha (paper Fig. 5).", _png(fig)))
    c = res.get("centralized", {})
    if "central_t" in traj:
        png = _trajectory_png(traj["central_t"], traj["central_x"], pr.n, c["p_predicted"],
                              f"centralized loop; dashed: predicted limits +-p = "
                              f"+-{c['p_predicted']:.4g}")
        figs.append(("centralized.png", "Agent states under the centralized optimal control "
                     "(paper Fig. 2); they settle on +-p (Theorem 1), dashed.", png))
        fig, ax = plt.subplots(figsize=(6, 3.5))
        k = np.arange(1, pr.n + 1)
        ax.bar(k - 0.2, traj["central_x"][-1, :pr.n], width=0.4, label="reached x(t_end)")
        ax.bar(k + 0.2, c["p_predicted"] * pr.alpha, width=0.4, label="target p * alpha")
        ax.set_xlabel("agent i")
        ax.set_ylabel("state")
        ax.legend(fontsize=8)
        ax.set_title("pattern reached vs target (centralized)")
        figs.append(("pattern_reached.png", "The state reached at the end of the centralized "
                     "simulation next to the target p * alpha: the bars pair up agent by agent.",
                     _png(fig)))
    d = res.get("distributed", {})
    if "dist_t" in traj:
        png = _trajectory_png(traj["dist_t"], traj["dist_xbar"], pr.n, d["p_predicted"],
                              f"distributed loop, chi = {float(traj['dist_chi']):.4g}; "
                              "dashed: Theorem 3 limits")
        figs.append(("distributed.png", "Agent states under the distributed control (paper Fig. 3); "
                     "dashed lines are Theorem 3's predicted limits +-p.", png))
        fig, ax = plt.subplots(figsize=(6, 4))
        E = np.maximum(traj["dist_errors"], 1e-300)
        for j in range(pr.m):
            ax.semilogy(traj["dist_t"], E[:, j], lw=1, label=f"leader {pr.leaders[j] + 1}")
        ax.set_xlabel("time t (dimensionless, as in the paper)")
        ax.set_ylabel("estimation error |e_j(t)|")
        ax.set_ylim(max(E.min(), 1e-20), E.max() * 10)
        if pr.m <= 10:
            ax.legend(fontsize=7)
        ax.set_title("observer estimation errors (log scale)")
        figs.append(("estimation_errors.png", "Estimation errors of each leader's observer; they "
                     "decay exponentially (Theorem 2).", _png(fig)))
    opt = res.get("optimality", {})
    if opt.get("riccati_ode"):
        Ts = np.array([o["Tf"] for o in opt["riccati_ode"]])
        gaps = np.array([opt["cost_infinite"] - o["cost"] for o in opt["riccati_ode"]])
        fig, ax = plt.subplots(figsize=(6, 4))
        ok = gaps > 0
        ax.semilogy(Ts[ok], gaps[ok], "o-", label="J_inf - J_T (Riccati ODE)")
        if opt.get("decay_rate_predicted") and ok.any():
            i0 = np.flatnonzero(ok)[0]
            ax.semilogy(Ts, gaps[i0] * np.exp(-opt["decay_rate_predicted"] * (Ts - Ts[i0])), "--",
                        label=f"predicted rate 2 sigma = {opt['decay_rate_predicted']:.3g}")
        ax.set_xlabel("horizon T_f (time units)")
        ax.set_ylabel("J_inf - J_T")
        ax.legend()
        ax.set_title("finite-horizon optimum approaching J_inf")
        figs.append(("horizon_gap.png", "J_inf - J_T against the horizon on a log axis, with the "
                     "rate predicted from the slowest closed-loop eigenvalue.", _png(fig)))
    ch = res.get("chi", {})
    if ch and ch.get("status") != "not_applicable":
        from .runner import CHI_KEYS
        keys = [k for k in CHI_KEYS if ch.get(k)]
        fig, ax = plt.subplots(figsize=(7, 4))
        vals = [ch["effective_gain"][k] or np.nan for k in keys]
        colors = ["tab:green" if ch["certified"][k] else ("tab:gray" if ch["certified"][k] is None
                  else "tab:red") for k in keys]
        ax.bar(range(len(keys)), vals, color=colors)
        ax.set_yscale("log")
        ax.set_xticks(range(len(keys)))
        ax.set_xticklabels(keys, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel("effective gain chi * lambda_max(T^-1)")
        ax.set_title("chi ladder (green certified, gray closed form, red uncertified)")
        figs.append(("chi_ladder.png", "The chi ladder on a log axis, from the paper's bound (16) "
                     "down to the exact stability threshold.", _png(fig)))
    return figs


def claims_table(sc, res):
    """(claim, paper, workbench, verdict, reason) rows."""
    rows = []
    a = res["assumptions"]
    rows.append(("Lemma 1: SP(alpha) = S(alpha) (ker Q = span alpha)", "holds if G connected",
                 _fmt(a["connected"]["holds"]), "holds" if a["connected"]["holds"] else "n/a",
                 a["connected"]["detail"]))
    c = res.get("centralized", {})
    if c.get("status") == "ok":
        rows.append(("Lemma 3: one zero eigenvalue, rest stable", "yes",
                     f"{c['n_nonnegative_eigenvalues']} eigenvalue(s) with Re >= 0; zero eigenvalue relative to norm "
                     f"{c['zero_eigenvalue_relative']:.1e}",
                     "holds" if c["n_nonnegative_eigenvalues"] == 1 else "differs", ""))
        rel = abs(c["p_simulated"] - c["p_predicted"]) / abs(c["p_predicted"])
        rows.append(("Theorem 1: x_inf = (psi_hat' xbar0) x*", "yes",
                     f"predicted {c['p_predicted']:.10g}, simulated {c['p_simulated']:.10g}",
                     "holds" if rel < 1e-6 else "differs", f"relative gap {rel:.1e}"))
    else:
        rows.append(("Lemma 3 / Theorem 1", "yes", "n/a", "not checkable", c.get("reason", "")))
    d = res.get("distributed", {})
    if d and d.get("status") == "ok":
        rows.append(("Theorem 2: estimation errors -> 0", "yes",
                     f"final/initial {d['estimation_error_final']:.1e}",
                     "holds" if d["estimation_error_final"] < 1e-8 else "differs", ""))
        rows.append(("Theorem 3: distributed limit", "yes",
                     f"predicted {d['p_predicted']:.10g}, simulated {d['p_simulated']:.10g}",
                     "holds" if d["relative_gap"] < 1e-6 else "differs",
                     f"relative gap {d['relative_gap']:.1e}, cond(W) {d['condition_W']:.1e}"))
    elif d:
        rows.append(("Theorems 2-3", "yes", "n/a", "not checkable", d.get("reason", "")))
    if sc.name.startswith("paper_3x3"):
        o = res.get("observer", {})
        l2 = res["graph"]["lambda2_leader_graph"]
        rows.append(("Section 5: lambda_2(L_1)", "0.198", f"{l2:.6f}",
                     "holds" if round(l2, 3) == 0.198 else "differs", ""))
        if o.get("status") == "ok":
            rows.append(("Section 5: chi = 3211 following (16)", "3211",
                         f"(16) = {o['chi_paper_bound']:.6g}; exact threshold {o['exact_threshold']:.6g}",
                         "differs", "see README reproduction notes"))
        if c.get("status") == "ok":
            rows.append(("Section 5: centralized limit ~ 3.3", "3.3", f"{c['p_predicted']:.6g}",
                         "holds" if abs(abs(c["p_predicted"]) - 3.3) < 0.05 else "differs",
                         "computed from the printed x(0), z(0), a = 4, unit control weight"))
        if d and d.get("status") == "ok":
            lo, hi = d["p_range_over_observer_box"]
            rows.append(("Section 5: distributed limit ~ 15.0", "15.0", f"{d['p_simulated']:.6g} "
                         f"(seeded xhat0); range over the box [{lo:.4g}, {hi:.4g}]",
                         "not checkable", "observer initial states not given in the paper"))
    return rows


def _md_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c).replace("|", "/") for c in r) + " |" for r in rows]
    return "\n".join(out)


def _tables(sc, res):
    out = [("Claims of the paper", ("claim", "paper", "workbench", "verdict", "reason"),
            claims_table(sc, res))]
    fh = res.get("finite_horizon")
    if fh:
        opt = res["optimality"]
        out.append(("Infinite horizon", ("quantity", "value"), [
            ("J_inf = 1/2 xbar0' P- xbar0", _fmt(opt["cost_infinite"], ".12g")),
            ("cost of the feedback, simulated over [0, inf)", _fmt(opt["feedback_cost_simulated"], ".12g")),
            ("|J_inf - J_T| / J_inf at the largest T_f", _fmt(opt["max_gap_largest_Tf"], ".2e")),
            ("J_T increasing in T_f / below J_inf", f"{_fmt(opt['J_T_increasing'])} / "
                                                      f"{_fmt(opt['J_T_below_J_inf'])}"),
            ("decay rate of J_inf - J_T: last two T_f / asymptotic (Riccati ODE) / predicted 2 sigma",
             f"{_fmt(opt['decay_rate_observed'], '.4g')} / "
             f"{_fmt((opt.get('decay_rate_asymptotic') or {}).get('rate'), '.4g')} / "
             f"{_fmt(opt['decay_rate_predicted'], '.4g')}"),
            ("shooting optima not below J_T (beyond the references' spread)",
             _fmt(opt.get("shooting_not_below_J_T")))]))
        if opt.get("riccati_ode") and "closed_form" in opt["riccati_ode"][0]:
            out.append(("Riccati ODE references", ("T_f", "trusted", "closed form", "Hamiltonian steps",
                                                   "steps", "relative spread"),
                        [(o["Tf"], o["method"], _fmt(o["closed_form"], ".12g"),
                          _fmt(o["hamiltonian"], ".12g"), o["hamiltonian_steps"],
                          _fmt(o["relative_spread"], ".1e")) for o in opt["riccati_ode"]]))
        out.append(("Analytic vs numerical optima", ("T_f", "method", "intervals", "solver", "status",
                                                     "cost", "Riccati ODE J_T", "rel. gap", "seconds"),
                    [(r["Tf"], r["method"], r["intervals"], r["solver"], r["status"], _fmt(r["cost"], ".10g"),
                      _fmt(r["riccati_ode_cost"], ".10g"), _fmt(r.get("relative_gap"), ".2e"),
                      _fmt(r["seconds"], ".3g")) for r in fh]))
    ch = res.get("chi", {})
    if ch and ch.get("status") != "not_applicable":
        from .runner import CHI_KEYS
        out.append(("chi ladder", ("rung", "chi", "effective gain", "certified", "ratio to threshold",
                                   "seconds", "note"),
                    [(k, _fmt(ch[k]), _fmt(ch["effective_gain"][k], ".4g"),
                      "closed form" if ch["certified"][k] is None else _fmt(ch["certified"][k]),
                      _fmt(ch["ratio_to_exact_threshold"][k], ".4g"), _fmt(ch["seconds"][k], ".3g"),
                      ch["reason"][k]) for k in CHI_KEYS]))
    a = res["assumptions"]
    out.insert(0, ("Assumptions", ("assumption", "holds", "detail"),
                   [(k, _fmt(v["holds"]), v["detail"]) for k, v in a.items()]))
    return out


def render_markdown(sc, res, figs):
    L = [f"# patternbench report: {sc.name}", "", sc.description, ""]
    for title, header, rows in _tables(sc, res):
        L += [f"## {title}", "", _md_table(header, rows), ""]
    L.append("## Figures")
    for name, cap, _ in figs:
        L += ["", f"![{cap}]({name})", "", f"*{cap}*"]
    return "\n".join(L) + "\n"


def render_html(sc, res, figs):
    esc = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>patternbench "
             f"{esc(sc.name)}</title><style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}"
             "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 6px}"
             "figure{display:inline-block;margin:8px;max-width:520px}img{max-width:100%}</style></head><body>",
             f"<h1>patternbench report: {esc(sc.name)}</h1><p>{esc(sc.description)}</p>"]
    for title, header, rows in _tables(sc, res):
        parts.append(f"<h2>{esc(title)}</h2><table><tr>" + "".join(f"<th>{esc(h)}</th>" for h in header)
                     + "</tr>" + "".join("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in r) + "</tr>"
                                         for r in rows) + "</table>")
    parts.append("<h2>Figures</h2>")
    for name, cap, png in figs:
        b64 = base64.b64encode(png).decode()
        parts.append(f"<figure><img alt='{esc(name)}' src='data:image/png;base64,{b64}'>"
                     f"<figcaption>{esc(cap)}</figcaption></figure>")
    parts.append("</body></html>")
    return "\n".join(parts)
