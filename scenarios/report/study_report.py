"""The study report: study.csv's table and one figure per numeric field and swept key."""

import html

import matplotlib.pyplot as plt
import numpy as np

from ..records import STUDY_FIELDS
from ..results import fmt_value
from .figures import png_bytes
from .page import figure_html, html_page

__all__ = ["study_figures", "render_study_html"]


def _numeric(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _field_figure(study, rows, field, key):
    """``field`` against ``key``: one line per combination of the other swept keys."""
    fig, ax = plt.subplots(figsize=(4.2, 3.0))
    others = [k for k in study.grid if k != key]
    groups = {}
    for r in rows:
        if _numeric(r.get(field)):
            groups.setdefault(tuple(r[k] for k in others), []).append((r[key], r[field]))
    for g, pg in groups.items():
        pg.sort()
        gx, gy = np.array(pg, dtype=float).T
        ax.plot(gx, gy, "o-", ms=3, lw=1, label=", ".join(f"{k}={v}" for k, v in zip(others, g)))
    if others and len(groups) <= 8:
        ax.legend(fontsize=6)
    x, y = np.array([(r[key], r[field]) for r in rows if _numeric(r.get(field))], dtype=float).T
    for vals, setter in ((x, ax.set_xscale), (y, ax.set_yscale)):
        if np.all(vals > 0) and vals.max() / vals.min() > 100:
            setter("log")
    ax.set_xlabel(key)
    ax.set_ylabel(field)
    return png_bytes(fig)


def study_figures(study, rows):
    """(title, png) per numeric result field against each numeric swept key (log axes for
    positive data spanning more than two decades)."""
    keys = [k for k in study.grid if all(_numeric(v) for v in study.grid[k])]
    return [(f"{field} against {key}", _field_figure(study, rows, field, key))
            for field in (*STUDY_FIELDS, "seconds")
            if any(_numeric(r.get(field)) for r in rows) for key in keys]


def render_study_html(study, rows):
    """study.csv's table and the figures, as one self-contained page."""
    esc = html.escape
    cols = ["point", *study.grid, "status", "error"]
    cols += [f for f in (*STUDY_FIELDS, "seconds") if any(r.get(f) not in ("", None) for r in rows)]
    parts = [f"<h1>patternbench study: {esc(study.name)}</h1>",
             f"<p>base scenario {esc(study.base)}; sections {esc(', '.join(study.sections))}; "
             f"{len(rows)} of {len(study.points)} points finished.</p><h2>Figures</h2>"]
    parts += [figure_html(png, title) for title, png in study_figures(study, rows)]
    parts.append("<h2>Points</h2><table><tr>" + "".join(f"<th>{esc(c)}</th>" for c in cols)
                 + "</tr>")
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c, "")
            cells.append(f"<td>{esc(fmt_value(v, '.6g') if isinstance(v, float) else str(v))}</td>")
        parts.append("<tr>" + "".join(cells) + "</tr>")
    parts.append("</table>")
    return html_page(f"patternbench study {study.name}", parts, width=1200, font=12,
                     pad="2px 5px", margin=6, fig="none")
