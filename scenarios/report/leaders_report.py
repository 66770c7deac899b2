"""The leaders report: the objective against k, the chosen leaders on the graph, the table."""

import html

import matplotlib.pyplot as plt

from ocp.model import PatternProblem

from ..results import fmt_value
from .figures import graph_figure, png_bytes
from .page import figure_html, html_page, table_html

__all__ = ["render_leaders_html"]


def _k_curve(result, rows):
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ks = [e["extra"] for e in rows]
    vals = [e["value"] for e in rows]
    ax.plot(ks, vals, "o-")
    if all(v > 0 for v in vals) and max(vals) / min(vals) > 100:
        ax.set_yscale("log")
    ax.set_xlabel("extra leaders k")
    ax.set_ylabel(result["objective"])
    ax.set_title("best objective against k")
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
    parts.append(table_html(
        ("k", "leaders", "value", "verified by run", "method", "sets evaluated", "reason"),
        [(e["extra"], e.get("leaders"), fmt_value(e.get("value"), ".8g"),
          fmt_value(e.get("verified")), e.get("method", ""), e.get("evaluated", ""),
          e.get("reason", "")) for e in result["best"]]))
    own = result["scenario_leaders"]
    parts.append(f"<p>The scenario's own leaders {esc(str(own['leaders']))}: "
                 f"{esc(fmt_value(own['value'], '.8g'))}</p>")
    return html_page(f"patternbench leaders {sc.name}", parts, margin=6, fig="360px")
