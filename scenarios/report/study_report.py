"""The study report: a heat map per field over a 2-D grid, one line per field for a 1-D
sweep, failed and not-applicable points drawn as such, and study.csv's table, sortable."""

import html

import matplotlib.colors
import matplotlib.pyplot as plt
import numpy as np

from ..records import STUDY_FIELDS
from ..results import fmt_value
from .figures import png_bytes
from .page import SORTABLE_SCRIPT, figure_html, html_page

__all__ = ["study_figures", "render_study_html", "cell_text_colour"]

# a field spanning more than this ratio gets a log axis or colour scale
_DECADES = 100.0
_CMAP = "viridis"


def cell_text_colour(rgba):
    """Black or white, whichever contrasts more with a cell of colour ``rgba``: by the
    relative luminance of WCAG 2 (sRGB channels linearised), black above 0.179, where the
    two contrast ratios are equal.

    >>> cell_text_colour((0.993, 0.906, 0.144, 1.0)), cell_text_colour((0.267, 0.005, 0.329, 1.0))
    ('black', 'white')
    """
    lin = [c / 12.92 if c <= 0.04045 else ((c + 0.055) / 1.055) ** 2.4 for c in rgba[:3]]
    luminance = 0.2126 * lin[0] + 0.7152 * lin[1] + 0.0722 * lin[2]
    return "black" if luminance > 0.179 else "white"


def _numeric(v):
    return isinstance(v, (int, float)) and not isinstance(v, bool) and np.isfinite(v)


def _spans_decades(vals):
    vals = np.asarray([v for v in vals if _numeric(v)], dtype=float)
    return vals.size > 1 and bool(np.all(vals > 0)) and vals.max() / vals.min() > _DECADES


def _state(row, field):
    """What a point shows for ``field``: its value, "failed" or "n/a"."""
    if row.get("status") == "failed":
        return "failed"
    v = row.get(field)
    return v if _numeric(v) else "n/a"


def _heatmap(study, rows, field, kx, ky):
    """``field`` over the grid of ``kx`` (columns) and ``ky`` (rows)."""
    xs, ys = list(study.grid[kx]), list(study.grid[ky])
    val = np.full((len(ys), len(xs)), np.nan)
    marks = {}
    for r in rows:
        i, j = ys.index(r[ky]), xs.index(r[kx])
        s = _state(r, field)
        if isinstance(s, str):
            marks[(i, j)] = s
        else:
            val[i, j] = s
    fig, ax = plt.subplots(figsize=(1.6 + 0.95 * len(xs), 1.2 + 0.6 * len(ys)))
    finite = val[np.isfinite(val)]
    norm = (matplotlib.colors.LogNorm(finite.min(), finite.max()) if _spans_decades(finite)
            else None)
    im = ax.imshow(np.ma.masked_invalid(val), cmap=_CMAP, norm=norm, aspect="auto",
                   origin="lower")
    fig.colorbar(im, ax=ax, label=field + (" (log)" if norm is not None else ""))
    for i in range(len(ys)):
        for j in range(len(xs)):
            if (i, j) in marks:
                failed = marks[(i, j)] == "failed"
                ax.add_patch(plt.Rectangle((j - 0.5, i - 0.5), 1, 1, facecolor="white",
                                           edgecolor="tab:red" if failed else "0.6",
                                           hatch="xx" if failed else "//", lw=0))
                ax.text(j, i, marks[(i, j)], ha="center", va="center", fontsize=7,
                        color="tab:red" if failed else "0.3")
            elif np.isfinite(val[i, j]) and len(xs) * len(ys) <= 144:
                ax.text(j, i, f"{val[i, j]:.3g}", ha="center", va="center", fontsize=8,
                        color=cell_text_colour(im.cmap(im.norm(val[i, j]))))
    ax.set_xticks(range(len(xs)), [f"{x:.4g}" for x in xs], fontsize=7)
    ax.set_yticks(range(len(ys)), [f"{y:.4g}" for y in ys], fontsize=7)
    ax.set_xlabel(kx)
    ax.set_ylabel(ky)
    ax.set_title(field, fontsize=9)
    return png_bytes(fig)


def _sweep_panels(rows, fields, key):
    """One panel per field against the one swept ``key`` (a swept key, or a result field such
    as graph.n): one line, failed and n/a points marked on the axis."""
    ncol = 3
    nrow = -(-len(fields) // ncol)
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.6 * nrow), squeeze=False)
    rows = [r for r in rows if _numeric(r.get(key))]
    log_x = _spans_decades([r[key] for r in rows])
    for ax, field in zip(axes.flat, fields):
        pts = sorted((r[key], _state(r, field)) for r in rows)
        good = [(x, s) for x, s in pts if not isinstance(s, str)]
        if good:
            ax.plot(*np.array(good, dtype=float).T, "o-", ms=3, lw=1)
        if _spans_decades([s for _, s in good]):
            ax.set_yscale("log")
        for label, colour, marker in (("failed", "tab:red", "x"), ("n/a", "0.5", "|")):
            bad = [x for x, s in pts if s == label]
            if bad:
                ax.plot(bad, [0.02] * len(bad), marker, color=colour, ms=8, ls="none",
                        transform=ax.get_xaxis_transform(), label=label, clip_on=False)
        if log_x:
            ax.set_xscale("log")
        if any(s in ("failed", "n/a") for _, s in pts):
            ax.legend(fontsize=6)
        ax.set_xlabel(key, fontsize=8)
        ax.set_title(field, fontsize=8)
        ax.tick_params(labelsize=7)
    for ax in list(axes.flat)[len(fields):]:
        ax.set_visible(False)
    fig.tight_layout()
    return png_bytes(fig)


def _lines(study, rows, field, key):
    """``field`` against ``key``: one line per combination of the other swept keys."""
    fig, ax = plt.subplots(figsize=(4.2, 3.0))
    others = [k for k in study.grid if k != key]
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r[k] for k in others), []).append((r[key], _state(r, field)))
    for g, pg in groups.items():
        good = sorted((x, s) for x, s in pg if not isinstance(s, str))
        if good:
            ax.plot(*np.array(good, dtype=float).T, "o-", ms=3, lw=1,
                    label=", ".join(f"{k}={v}" for k, v in zip(others, g)))
        bad = [x for x, s in pg if s == "failed"]
        if bad:
            ax.plot(bad, [0.02] * len(bad), "x", color="tab:red", ms=8, ls="none",
                    transform=ax.get_xaxis_transform(), clip_on=False)
    if len(groups) <= 8:
        ax.legend(fontsize=6)
    if _spans_decades([r[key] for r in rows]):
        ax.set_xscale("log")
    if _spans_decades([r.get(field) for r in rows]):
        ax.set_yscale("log")
    ax.set_xlabel(key)
    ax.set_ylabel(field)
    return png_bytes(fig)


def study_figures(study, rows):
    """(title, png) pairs: a heat map per field for a grid of two numeric keys, one figure
    with a line per field for a single key, lines per combination of the other keys
    otherwise. Log scales where a field's positive values span more than two decades."""
    keys = [k for k in study.grid if all(_numeric(v) for v in study.grid[k])]
    # the graph's n and m are the sweep's coordinates, not its outcomes
    fields = [f for f in (*STUDY_FIELDS, "seconds")
              if not f.startswith("graph.") and any(_numeric(r.get(f)) for r in rows)]
    if not rows or not keys or not fields:
        return []
    if study.zipped and set(study.grid) == set(study.zipped):
        # one axis of keys moving together (a size sweep): against the number of agents
        x = "graph.n" if any(_numeric(r.get("graph.n")) for r in rows) else study.zipped[0]
        return [(f"every field against {x}", _sweep_panels(rows, fields, x))]
    if len(keys) == 1 and len(study.grid) == 1:
        return [(f"every field against {keys[0]}", _sweep_panels(rows, fields, keys[0]))]
    if len(keys) == 2 and len(study.grid) == 2:
        kx, ky = keys
        return [(f"{f} over {kx} and {ky}", _heatmap(study, rows, f, kx, ky)) for f in fields]
    return [(f"{f} against {k}", _lines(study, rows, f, k)) for f in fields for k in keys]


def _growth_table(growth):
    """The fitted power laws y = c n^b of study.json's ``growth``, as a table."""
    if not growth:
        return []
    esc = html.escape
    out = ["<h2>Growth with n</h2><p>Least-squares fits of log y on log n over the points "
           "with a value (study.json <code>growth</code>).</p><table><tr><th>field</th>"
           "<th>exponent b</th><th>prefactor c</th><th>points</th><th>n</th>"
           "<th>largest |log residual|</th></tr>"]
    for f, g in growth.items():
        out.append(f"<tr><td>{esc(f)}</td><td>{g['exponent']:.3f}</td>"
                   f"<td>{g['prefactor']:.3g}</td><td>{g['points']}</td>"
                   f"<td>{g['n'][0]:.0f} to {g['n'][1]:.0f}</td>"
                   f"<td>{g['log_residual']:.2g}</td></tr>")
    out.append("</table>")
    return out


def render_study_html(study, rows, growth=None):
    """The figures, the fitted growth exponents (study.json's ``growth``, if given) and
    study.csv's table (sortable by a click on a header), one page."""
    esc = html.escape
    cols = ["point", *study.grid, "status", "error"]
    cols += [f for f in (*STUDY_FIELDS, "seconds") if any(r.get(f) not in ("", None) for r in rows)]
    counts = {s: sum(r.get("status") == s for r in rows) for s in ("ok", "failed",
                                                                    "not_applicable")}
    parts = [f"<h1>patternbench study: {esc(study.name)}</h1>",
             f"<p>base scenario {esc(study.base)}; sections {esc(', '.join(study.sections))}; "
             f"{len(rows)} of {len(study.points)} points finished: "
             + ", ".join(f"{v} {k.replace('_', ' ')}" for k, v in counts.items() if v)
             + ".</p><h2>Figures</h2>"]
    parts += [figure_html(png, title) for title, png in study_figures(study, rows)]
    parts += _growth_table(growth)
    # a wide table scrolls inside its own frame instead of widening the page
    parts.append("<h2>Points</h2><p>Click a column's header to sort by it.</p>"
                 "<div style='overflow-x:auto;max-width:100%'><table class='sortable'><tr>"
                 + "".join(f"<th>{esc(c)}</th>" for c in cols) + "</tr>")
    for r in rows:
        cells = []
        for c in cols:
            v = r.get(c, "")
            text = fmt_value(v, '.6g') if isinstance(v, float) else str(v)
            raw = repr(float(v)) if _numeric(v) else text
            cells.append(f"<td data-sort='{esc(raw)}'>{esc(text)}</td>")
        parts.append("<tr>" + "".join(cells) + "</tr>")
    parts.append("</table></div>")
    return html_page(f"patternbench study {study.name}", parts, width=1200, font=12,
                     pad="2px 5px", margin=6, fig="none", extra_head=SORTABLE_SCRIPT)
