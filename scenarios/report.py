"""Report: figures (matplotlib, PNG), report.md / report.html and the comparison text.

Everything here renders a :class:`~scenarios.records.RunResult`; nothing is
recomputed or re-simulated. The tables carry the values of results.json
verbatim (formatted), so a reader can cross-check.
"""

import base64
import html
import io

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from .results import fmt_value  # noqa: E402

__all__ = ["make_figures", "claims_table", "render_markdown", "render_html", "trajectories",
           "format_comparison"]


_fmt = fmt_value


def _png(fig):
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")
    plt.close(fig)
    return buf.getvalue()


def trajectories(run):
    """The arrays the figures need, as the sections computed them (saved as trajectories.npz
    so that ``figures`` redraws without recomputing)."""
    out = {}
    traj = run.core.trajectory
    if traj is not None:
        out["central_t"], out["central_x"] = traj["t"], traj["x"]
    ob = run.observer
    if ob is not None and ob.run is not None and ob.distributed.status == "ok":
        out["dist_t"], out["dist_xbar"], out["dist_errors"] = ob.run.t, ob.run.xbar, ob.run.errors
        out["dist_chi"] = np.array(ob.run.chi)
    return out


def format_comparison(fh):
    """The analytic-vs-numerical table as text (``patternbench compare``)."""
    opt = fh.optimality
    if opt.status == "not_applicable":
        return f"comparison not applicable: {opt.reason}"
    L = [f"J_inf = 1/2 xbar0' P- xbar0 = {opt.cost_infinite:.12g}",
         f"{'T_f':>6s} {'method':>26s} {'K':>6s} {'solver':>7s} {'cost':>18s} {'Riccati ODE J_T':>18s} "
         f"{'rel. gap':>9s} {'s':>7s}  status"]
    for r in fh.rows:
        cost = "n/a" if r.cost is None else f"{r.cost:.12g}"
        gap = "n/a" if r.relative_gap is None else f"{r.relative_gap:.2e}"
        L.append(f"{r.Tf:6g} {r.method:>26s} {r.intervals:6d} {r.solver:>7s} {cost:>18s} "
                 f"{r.riccati_ode_cost:18.12g} {gap:>9s} {r.seconds:7.3f}  {r.status}")
    L.append(f"J_T increasing: {opt.J_T_increasing}; below J_inf: {opt.J_T_below_J_inf}; "
             f"decay rate of J_inf - J_T observed {opt.decay_rate_observed} between the last two "
             f"horizons, {(opt.decay_rate_asymptotic or {}).get('rate')} asymptotically, vs "
             f"predicted {opt.decay_rate_predicted}")
    L.append(f"shooting optima not below J_T: {opt.shooting_not_below_J_T}")
    for o in opt.riccati_ode or []:
        if "closed_form" in o:
            L.append(f"  J_T at T_f = {o['Tf']:g}: {o['method']} trusted; closed form "
                     f"{o['closed_form']:.12g}, Hamiltonian steps {_fmt(o['hamiltonian'], '.12g')} "
                     f"({o['hamiltonian_steps']} steps), spread {_fmt(o['relative_spread'], '.1e')}"
                     + (f" [{o['note']}]" if o.get("note") else ""))
    return "\n".join(L)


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


def _graph_figure(pr):
    """The graph with its leaders and the target pattern (a heat map for grids, paper Fig. 5)."""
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
    return [("graph_pattern.png", "The graph with its leaders (red frames or rings) and the target "
             "pattern alpha (paper Fig. 5).", _png(fig))]


def _centralized_figures(pr, c, traj):
    """The centralized trajectories (paper Fig. 2) and the pattern reached against the target."""
    if "central_t" not in traj:
        return []
    figs = []
    png = _trajectory_png(traj["central_t"], traj["central_x"], pr.n, c.p_predicted,
                          f"centralized loop; dashed: predicted limits +-p = "
                          f"+-{c.p_predicted:.4g}")
    figs.append(("centralized.png", "Agent states under the centralized optimal control "
                 "(paper Fig. 2); they settle on +-p (Theorem 1), dashed.", png))
    fig, ax = plt.subplots(figsize=(6, 3.5))
    k = np.arange(1, pr.n + 1)
    ax.bar(k - 0.2, traj["central_x"][-1, :pr.n], width=0.4, label="reached x(t_end)")
    ax.bar(k + 0.2, c.p_predicted * pr.alpha, width=0.4, label="target p * alpha")
    ax.set_xlabel("agent i")
    ax.set_ylabel("state")
    ax.legend(fontsize=8)
    ax.set_title("pattern reached vs target (centralized)")
    figs.append(("pattern_reached.png", "The state reached at the end of the centralized "
                 "simulation next to the target p * alpha: the bars pair up agent by agent.",
                 _png(fig)))
    return figs


def _distributed_figures(pr, d, traj):
    """The distributed trajectories (paper Fig. 3) and the estimation errors (log)."""
    if "dist_t" not in traj or d is None:
        return []
    figs = []
    png = _trajectory_png(traj["dist_t"], traj["dist_xbar"], pr.n, d.p_predicted,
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
    return figs


def _horizon_figures(opt):
    """J_inf - J_T against the horizon, with the predicted rate."""
    figs = []
    if opt is not None and opt.riccati_ode:
        Ts = np.array([o["Tf"] for o in opt.riccati_ode])
        gaps = np.array([opt.cost_infinite - o["cost"] for o in opt.riccati_ode])
        fig, ax = plt.subplots(figsize=(6, 4))
        ok = gaps > 0
        ax.semilogy(Ts[ok], gaps[ok], "o-", label="J_inf - J_T (Riccati ODE)")
        if opt.decay_rate_predicted and ok.any():
            i0 = np.flatnonzero(ok)[0]
            ax.semilogy(Ts, gaps[i0] * np.exp(-opt.decay_rate_predicted * (Ts - Ts[i0])), "--",
                        label=f"predicted rate 2 sigma = {opt.decay_rate_predicted:.3g}")
        ax.set_xlabel("horizon T_f (time units)")
        ax.set_ylabel("J_inf - J_T")
        ax.legend()
        ax.set_title("finite-horizon optimum approaching J_inf")
        figs.append(("horizon_gap.png", "J_inf - J_T against the horizon on a log axis, with the "
                     "rate predicted from the slowest closed-loop eigenvalue.", _png(fig)))
    return figs


def _ladder_figures(ch):
    """The chi ladder's effective gains on a log axis, coloured by certificate."""
    figs = []
    if ch is not None and ch.status != "not_applicable":
        rungs = [r for r in ch.rungs if r.chi]
        keys = [r.key for r in rungs]
        fig, ax = plt.subplots(figsize=(7, 4))
        vals = [r.effective_gain or np.nan for r in rungs]
        colors = ["tab:green" if r.certified else ("tab:gray" if r.certified is None
                  else "tab:red") for r in rungs]
        ax.bar(range(len(keys)), vals, color=colors)
        ax.set_yscale("log")
        ax.set_xticks(range(len(keys)))
        ax.set_xticklabels(keys, rotation=30, ha="right", fontsize=8)
        ax.set_ylabel("effective gain chi * lambda_max(T^-1)")
        ax.set_title("chi ladder (green certified, gray closed form, red uncertified)")
        figs.append(("chi_ladder.png", "The chi ladder on a log axis, from the paper's bound (16) "
                     "down to the exact stability threshold.", _png(fig)))
    return figs


def make_figures(sc, run, traj):
    """Returns a list of (filename, caption, png bytes), from a run and its trajectories."""
    pr = sc.problem
    d = run.observer.distributed if run.observer is not None else None
    opt = run.finite_horizon.optimality if run.finite_horizon is not None else None
    return (_graph_figure(pr) + _centralized_figures(pr, run.core.centralized, traj)
            + _distributed_figures(pr, d, traj) + _horizon_figures(opt) + _ladder_figures(run.chi))


def agrees_with_printed(value, printed):
    """True when ``value`` rounds to ``printed`` at the digits the paper printed it with."""
    text = repr(float(printed))
    decimals = len(text.split(".")[1]) if "." in text and "e" not in text else 0
    return bool(abs(value - printed) <= 0.5 * 10.0 ** (-decimals) * (1 + 1e-12))


def _verdict(ok):
    return "holds" if ok else "differs"


def _paper_rows(run, ref):
    """Rows for the values the scenario's [reference] table says the paper prints."""
    rows = []
    c = run.core.centralized
    ob = run.observer
    l2 = run.core.graph.lambda2_leader_graph
    if ref.lambda2 is not None:
        rows.append(("Section 5: lambda_2(L_1)", _fmt(ref.lambda2), f"{l2:.6f}",
                     _verdict(agrees_with_printed(l2, ref.lambda2)), ""))
    if ref.chi is not None and ob is not None and ob.observer.status == "ok":
        o = ob.observer
        bound = o.chi_paper_bound
        rows.append((f"Section 5: chi = {_fmt(ref.chi)} following (16)", _fmt(ref.chi),
                     f"(16) = {_fmt(bound)}; exact threshold {_fmt(o.exact_threshold)}",
                     _verdict(bound is not None and agrees_with_printed(bound, ref.chi)),
                     "see docs/reproduction.md"))
    if ref.p_centralized is not None and c.status == "ok":
        rows.append((f"Section 5: centralized limit ~ {_fmt(ref.p_centralized)}",
                     _fmt(ref.p_centralized), f"{c.p_predicted:.6g}",
                     _verdict(agrees_with_printed(abs(c.p_predicted), ref.p_centralized)),
                     "computed from the printed x(0), z(0), a = 4, unit control weight"))
    if ref.p_distributed is not None and ob is not None and ob.distributed.status == "ok":
        d = ob.distributed
        lo, hi = d.p_range_over_observer_box
        rows.append((f"Section 5: distributed limit ~ {_fmt(ref.p_distributed)}",
                     _fmt(ref.p_distributed), f"{d.p_simulated:.6g} "
                     f"(seeded xhat0); range over the box [{lo:.4g}, {hi:.4g}]",
                     "not checkable", "observer initial states not given in the paper"))
    return rows


def claims_table(sc, run):
    """(claim, paper, workbench, verdict, reason) rows."""
    rows = []
    a = run.core.assumptions
    rows.append(("Lemma 1: SP(alpha) = S(alpha) (ker Q = span alpha)", "holds if G connected",
                 _fmt(a["connected"]["holds"]), "holds" if a["connected"]["holds"] else "n/a",
                 a["connected"]["detail"]))
    c = run.core.centralized
    if c.status == "ok":
        rows.append(("Lemma 3: one zero eigenvalue, rest stable", "yes",
                     f"{c.n_nonnegative_eigenvalues} eigenvalue(s) with Re >= 0; zero eigenvalue "
                     f"relative to norm {c.zero_eigenvalue_relative:.1e}",
                     "holds" if c.n_nonnegative_eigenvalues == 1 else "differs", ""))
        rel = abs(c.p_simulated - c.p_predicted) / abs(c.p_predicted) if c.p_predicted else None
        several = c.zero_modes is not None and c.zero_modes > 1
        rows.append(("Theorem 1: x_inf = (psi_hat' xbar0) x*", "yes",
                     f"predicted {c.p_predicted:.10g}, simulated {c.p_simulated:.10g}",
                     "differs" if several or rel is None or not rel < 1e-6 else "holds",
                     (f"{c.zero_modes} zero modes: the limit is {_fmt(c.limit_pattern_residual, '.1e')} "
                      "away from the pattern ray" if several else f"relative gap {_fmt(rel, '.1e')}")))
    else:
        rows.append(("Lemma 3 / Theorem 1", "yes", "n/a", "not checkable", c.reason or ""))
    d = run.observer.distributed if run.observer is not None else None
    if d is not None and d.status == "ok":
        rows.append(("Theorem 2: estimation errors -> 0", "yes",
                     f"final/initial {d.estimation_error_final:.1e}",
                     "holds" if d.estimation_error_final < 1e-8 else "differs", ""))
        rows.append(("Theorem 3: distributed limit", "yes",
                     f"predicted {d.p_predicted:.10g}, simulated {d.p_simulated:.10g}",
                     "holds" if d.relative_gap < 1e-6 else "differs",
                     f"relative gap {d.relative_gap:.1e}, cond(W) {d.condition_W:.1e}"))
    elif d is not None:
        rows.append(("Theorems 2-3", "yes", "n/a", "not checkable", d.reason or ""))
    return rows + _paper_rows(run, sc.reference)


def _md_table(header, rows):
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(str(c).replace("|", "/") for c in r) + " |" for r in rows]
    return "\n".join(out)


def _optimality_rows(opt):
    return [
        ("J_inf = 1/2 xbar0' P- xbar0", _fmt(opt.cost_infinite, ".12g")),
        ("cost of the feedback, simulated over [0, inf)", _fmt(opt.feedback_cost_simulated, ".12g")),
        ("|J_inf - J_T| / J_inf at the largest T_f", _fmt(opt.max_gap_largest_Tf, ".2e")),
        ("J_T increasing in T_f / below J_inf", f"{_fmt(opt.J_T_increasing)} / "
                                                  f"{_fmt(opt.J_T_below_J_inf)}"),
        ("decay rate of J_inf - J_T: last two T_f / asymptotic (Riccati ODE) / predicted 2 sigma",
         f"{_fmt(opt.decay_rate_observed, '.4g')} / "
         f"{_fmt((opt.decay_rate_asymptotic or {}).get('rate'), '.4g')} / "
         f"{_fmt(opt.decay_rate_predicted, '.4g')}"),
        ("shooting optima not below J_T (beyond the references' spread)",
         _fmt(opt.shooting_not_below_J_T))]


def _tables(sc, run):
    a = run.core.assumptions
    out = [("Assumptions", ("assumption", "holds", "detail"),
            [(k, _fmt(v["holds"]), v["detail"]) for k, v in a.items()]),
           ("Claims of the paper", ("claim", "paper", "workbench", "verdict", "reason"),
            claims_table(sc, run))]
    fh = run.finite_horizon
    if fh is not None and fh.rows:
        opt = fh.optimality
        out.append(("Infinite horizon", ("quantity", "value"), _optimality_rows(opt)))
        if opt.riccati_ode and "closed_form" in opt.riccati_ode[0]:
            out.append(("Riccati ODE references", ("T_f", "trusted", "closed form", "Hamiltonian steps",
                                                   "steps", "relative spread"),
                        [(o["Tf"], o["method"], _fmt(o["closed_form"], ".12g"),
                          _fmt(o["hamiltonian"], ".12g"), o["hamiltonian_steps"],
                          _fmt(o["relative_spread"], ".1e")) for o in opt.riccati_ode]))
        out.append(("Analytic vs numerical optima", ("T_f", "method", "intervals", "solver", "status",
                                                     "cost", "Riccati ODE J_T", "rel. gap", "seconds"),
                    [(r.Tf, r.method, r.intervals, r.solver, r.status, _fmt(r.cost, ".10g"),
                      _fmt(r.riccati_ode_cost, ".10g"), _fmt(r.relative_gap, ".2e"),
                      _fmt(r.seconds, ".3g")) for r in fh.rows]))
    ch = run.chi
    if ch is not None and ch.status != "not_applicable":
        out.append(("chi ladder", ("rung", "chi", "effective gain", "certified", "ratio to threshold",
                                   "seconds", "note"),
                    [(r.key, _fmt(r.chi), _fmt(r.effective_gain, ".4g"),
                      "closed form" if r.certified is None else _fmt(r.certified),
                      _fmt(r.ratio_to_exact_threshold, ".4g"), _fmt(r.seconds, ".3g"),
                      r.reason) for r in ch.rungs]))
    if run.seconds:
        out.append(("Seconds by section", ("section", "seconds"),
                    [(k, _fmt(v, ".3g")) for k, v in run.seconds.items()]))
    return out


def render_markdown(sc, run, figs):
    L = [f"# patternbench report: {sc.name}", "", sc.description, ""]
    for title, header, rows in _tables(sc, run):
        L += [f"## {title}", "", _md_table(header, rows), ""]
    L.append("## Figures")
    for name, cap, _ in figs:
        L += ["", f"![{cap}]({name})", "", f"*{cap}*"]
    return "\n".join(L) + "\n"


def render_html(sc, run, figs):
    esc = html.escape
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>patternbench "
             f"{esc(sc.name)}</title><style>body{{font-family:sans-serif;max-width:1100px;margin:auto}}"
             "table{border-collapse:collapse;font-size:13px}td,th{border:1px solid #ccc;padding:3px 6px}"
             "figure{display:inline-block;margin:8px;max-width:520px}img{max-width:100%}</style></head><body>",
             f"<h1>patternbench report: {esc(sc.name)}</h1><p>{esc(sc.description)}</p>"]
    for title, header, rows in _tables(sc, run):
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


def _numeric(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def study_figures(study, rows):
    """(title, png) per numeric result field against each numeric swept key (log axes for
    positive data spanning more than two decades)."""
    from .studies import STUDY_FIELDS
    figs = []
    keys = [k for k in study.grid if all(_numeric(v) for v in study.grid[k])]
    for field in (*STUDY_FIELDS, "seconds"):
        ys = [r.get(field) for r in rows]
        if not any(_numeric(y) for y in ys):
            continue
        for key in keys:
            pts = [(r[key], r[field]) for r in rows if _numeric(r.get(field))]
            x, y = np.array(pts, dtype=float).T
            fig, ax = plt.subplots(figsize=(4.2, 3.0))
            others = [k for k in study.grid if k != key]
            groups = {}   # one line per combination of the other keys (one line if none)
            for r in rows:
                if _numeric(r.get(field)):
                    groups.setdefault(tuple(r[k] for k in others), []).append((r[key], r[field]))
            for g, pg in groups.items():
                pg.sort()
                gx, gy = np.array(pg, dtype=float).T
                ax.plot(gx, gy, "o-", ms=3, lw=1,
                        label=", ".join(f"{k}={v}" for k, v in zip(others, g)))
            if others and len(groups) <= 8:
                ax.legend(fontsize=6)
            for vals, setter in ((x, ax.set_xscale), (y, ax.set_yscale)):
                if np.all(vals > 0) and vals.max() / vals.min() > 100:
                    setter("log")
            ax.set_xlabel(key)
            ax.set_ylabel(field)
            figs.append((f"{field} against {key}", _png(fig)))
    return figs


def render_study_html(study, rows):
    """study.csv's table and the figures, as one self-contained page."""
    esc = html.escape
    cols = ["point", *study.grid, "status", "error"]
    from .studies import STUDY_FIELDS
    cols += [f for f in (*STUDY_FIELDS, "seconds") if any(r.get(f) not in ("", None) for r in rows)]
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>patternbench study "
             f"{esc(study.name)}</title><style>body{{font-family:sans-serif;max-width:1200px;"
             "margin:auto}table{border-collapse:collapse;font-size:12px}td,th{border:1px solid "
             "#ccc;padding:2px 5px}figure{display:inline-block;margin:6px}</style></head><body>",
             f"<h1>patternbench study: {esc(study.name)}</h1>",
             f"<p>base scenario {esc(study.base)}; sections {esc(', '.join(study.sections))}; "
             f"{len(rows)} of {len(study.points)} points finished.</p><h2>Figures</h2>"]
    for title, png in study_figures(study, rows):
        b64 = base64.b64encode(png).decode()
        parts.append(f"<figure><img alt='{esc(title)}' src='data:image/png;base64,{b64}'>"
                     f"<figcaption>{esc(title)}</figcaption></figure>")
    parts.append("<h2>Points</h2><table><tr>" + "".join(f"<th>{esc(c)}</th>" for c in cols) + "</tr>")
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c, "")
            cells.append(f"<td>{esc(fmt_value(v, '.6g') if isinstance(v, float) else str(v))}</td>")
        parts.append("<tr>" + "".join(cells) + "</tr>")
    parts.append("</table></body></html>")
    return "\n".join(parts)


def render_leaders_html(sc, result):
    """The objective against k, the graph with the chosen leaders for each k, and the table."""
    from ocp.model import PatternProblem
    esc = html.escape
    pr = sc.problem
    rows = [e for e in result["best"] if e.get("leaders")]
    parts = ["<!doctype html><html><head><meta charset='utf-8'><title>patternbench leaders "
             f"{esc(sc.name)}</title><style>body{{font-family:sans-serif;max-width:1100px;"
             "margin:auto}table{border-collapse:collapse;font-size:13px}td,th{border:1px solid "
             "#ccc;padding:3px 6px}figure{display:inline-block;margin:6px;max-width:360px}"
             "img{max-width:100%}</style></head><body>",
             f"<h1>Leader selection: {esc(sc.name)}, objective {esc(result['objective'])}</h1>",
             f"<p>required leaders (Assumption 2): {esc(str(result['required']))}</p>"]
    if rows:
        fig, ax = plt.subplots(figsize=(5, 3.2))
        ks = [e["extra"] for e in rows]
        vals = [e["value"] for e in rows]
        ax.plot(ks, vals, "o-")
        if all(v > 0 for v in vals) and max(vals) / min(vals) > 100:
            ax.set_yscale("log")
        ax.set_xlabel("extra leaders k")
        ax.set_ylabel(result["objective"])
        ax.set_title("best objective against k")
        b64 = base64.b64encode(_png(fig)).decode()
        parts.append(f"<figure><img src='data:image/png;base64,{b64}'><figcaption>objective "
                     "against k</figcaption></figure>")
    for e in rows:
        p = PatternProblem(pr.graph, pr.alpha, [i - 1 for i in e["leaders"]], pr.a, pr.r)
        png = _graph_figure(p)[0][2]
        b64 = base64.b64encode(png).decode()
        parts.append(f"<figure><img src='data:image/png;base64,{b64}'><figcaption>k = "
                     f"{e['extra']}: {esc(str(e['leaders']))}</figcaption></figure>")
    parts.append("<table><tr><th>k</th><th>leaders</th><th>value</th><th>verified by run</th>"
                 "<th>method</th><th>sets evaluated</th><th>reason</th></tr>")
    for e in result["best"]:
        parts.append("<tr>" + "".join(f"<td>{esc(str(c))}</td>" for c in (
            e["extra"], e.get("leaders"), fmt_value(e.get("value"), ".8g"),
            fmt_value(e.get("verified")), e.get("method", ""), e.get("evaluated", ""),
            e.get("reason", ""))) + "</tr>")
    own = result["scenario_leaders"]
    parts.append(f"</table><p>The scenario's own leaders {esc(str(own['leaders']))}: "
                 f"{esc(fmt_value(own['value'], '.8g'))}</p></body></html>")
    return "\n".join(parts)
