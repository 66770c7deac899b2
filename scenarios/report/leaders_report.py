"""The leaders report: the objective against k, the chosen leaders on the graph, the table."""

import html

import matplotlib.pyplot as plt

from ocp.model import PatternProblem

from ..results import fmt_value
from .figures import graph_figure, png_bytes
from .page import SORTABLE_SCRIPT, figure_html, html_page, table_html

__all__ = ["render_leaders_html"]


def _k_curve(result, rows):
    """The best value against k: proven optima filled, heuristic points open, and the
    lower bound of an unfinished branch and bound as a bar below its point."""
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ks = [e["extra"] for e in rows]
    vals = [e["value"] for e in rows]
    ax.plot(ks, vals, "-", color="0.6", lw=1, zorder=1)
    for proven, style in ((True, dict(marker="o", color="tab:blue", label="proven optimal")),
                          (False, dict(marker="o", mfc="white", color="tab:orange",
                                       label="heuristic or unfinished (not proven)"))):
        pts = [(e["extra"], e["value"]) for e in rows if bool(e.get("proven_optimal")) == proven]
        if pts:
            ax.plot(*zip(*pts), ls="none", ms=7, zorder=2, **style)
    for e in rows:
        if not e.get("proven_optimal") and e.get("lower_bound") is not None:
            ax.vlines(e["extra"], e["lower_bound"], e["value"], color="tab:orange", lw=2)
    if all(v > 0 for v in vals) and max(vals) / min(vals) > 100:
        ax.set_yscale("log")
    ax.set_xticks(ks)
    ax.set_xlabel("extra leaders k")
    ax.set_ylabel(result["objective"])
    ax.set_title("best objective against k")
    ax.legend(fontsize=7)
    return png_bytes(fig)


def render_leaders_html(sc, result):
    """The objective against k, the graph with the chosen leaders for each k, and the table."""
    esc = html.escape
    pr = sc.problem
    rows = [e for e in result["best"] if e.get("leaders")]
    parts = [f"<h1>Leader selection: {esc(sc.name)}, objective {esc(result['objective'])}</h1>",
             f"<p>required leaders (Assumption 2): {esc(str(result['required']))}</p>"]
    if rows:
        parts.append(figure_html(_k_curve(result, rows), "objective against k"))
    for e in rows:
        p = PatternProblem(pr.graph, pr.alpha, [i - 1 for i in e["leaders"]], pr.a, pr.r)
        parts.append(figure_html(graph_figure(p)[0][2], f"k = {e['extra']}: {e['leaders']}"))
    parts.append("<p>Click a column's header to sort by it.</p>")
    parts.append(table_html(
        ("k", "leaders", "value", "proven optimal", "lower bound", "verified by run", "method",
         "sets evaluated", "failed", "reason"),
        [(e["extra"], e.get("leaders"), fmt_value(e.get("value"), ".8g"),
          fmt_value(e.get("proven_optimal")), fmt_value(e.get("lower_bound"), ".8g"),
          fmt_value(e.get("verified")), e.get("method", ""), e.get("evaluated", ""),
          e.get("failed", ""), e.get("reason", "")) for e in result["best"]],
        attrs=" class='sortable'"))
    if result.get("failures"):
        parts.append("<h2>Failed evaluations</h2>")
        parts.append(table_html(("k", "leaders", "reason"),
                                [(f["extra"], f["leaders"], f["reason"])
                                 for f in result["failures"]]))
    own = result["scenario_leaders"]
    parts.append(f"<p>The scenario's own leaders {esc(str(own['leaders']))}: "
                 f"{esc(fmt_value(own['value'], '.8g'))}</p>")
    return html_page(f"patternbench leaders {sc.name}", parts, margin=6, fig="360px",
                     extra_head=SORTABLE_SCRIPT)
