"""One self-contained HTML page: the shared head and style, figures inlined as base64 PNG."""

import base64
import html

__all__ = ["html_page", "figure_html", "table_html", "SORTABLE_SCRIPT", "Note", "NOTE_WORDS"]

#: Most words of a note's short form.
NOTE_WORDS = 12


class Note:
    """A long reason shown short: its first clause, at most :data:`NOTE_WORDS` words, with the
    whole text one click away in HTML (a ``details`` element); ``str`` is the short form.

    >>> n = Note("certified: LMI eigenvalues, Hurwitz W(chi) and a simulation agree; the "
    ...          "barrier method stalled at a point whose margin is at the rounding level")
    >>> str(n)
    'certified: LMI eigenvalues, Hurwitz W(chi) and a simulation agree …'
    """

    def __init__(self, text):
        self.text = "" if text is None else str(text)
        first = self.text.split("; ")[0]
        words = first.split()
        short = " ".join(words[:NOTE_WORDS])
        self.short = short + (" …" if short != self.text else "")

    def __str__(self):
        return self.short

    def html(self):
        esc = html.escape
        if self.short == self.text:
            return esc(self.text)
        return (f"<details><summary>{esc(self.short)}</summary>{esc(self.text)}</details>")

#: Sorts a table of class "sortable" by the column whose header is clicked (again: the other
#: way): numbers by value (a cell's data-sort attribute, else its text), empty cells last.
SORTABLE_SCRIPT = """<script>
document.addEventListener('DOMContentLoaded', function () {
  document.querySelectorAll('table.sortable').forEach(function (table) {
    var head = table.rows[0];
    Array.prototype.forEach.call(head.cells, function (th, col) {
      th.style.cursor = 'pointer';
      th.title = 'sort by this column';
      th.addEventListener('click', function () {
        var dir = th.dataset.dir === 'asc' ? -1 : 1;
        th.dataset.dir = dir === 1 ? 'asc' : 'desc';
        var body = Array.prototype.slice.call(table.rows, 1);
        var key = function (row) {
          var c = row.cells[col];
          return c === undefined ? '' : (c.dataset.sort !== undefined ? c.dataset.sort : c.textContent);
        };
        body.sort(function (a, b) {
          var x = key(a), y = key(b);
          if (x === '' || y === '') { return (x === '') - (y === ''); }
          var nx = Number(x), ny = Number(y);
          if (!isNaN(nx) && !isNaN(ny)) { return dir * (nx - ny); }
          return dir * x.localeCompare(y, undefined, {numeric: true});
        });
        body.forEach(function (row) { row.parentNode.appendChild(row); });
      });
    });
  });
});
</script>"""

_STYLE = ("body{{font-family:sans-serif;max-width:{width}px;margin:auto}}"
          "table{{border-collapse:collapse;font-size:{font}px}}"
          "td,th{{border:1px solid #ccc;padding:{pad}}}"
          "figure{{display:inline-block;margin:{margin}px;max-width:{fig}}}img{{max-width:100%}}")


def html_page(title, parts, width=1100, font=13, pad="3px 6px", margin=8, fig="520px",
              extra_head=""):
    """The page around ``parts`` (HTML strings, already escaped)."""
    style = _STYLE.format(width=width, font=font, pad=pad, margin=margin, fig=fig)
    head = (f"<!doctype html><html><head><meta charset='utf-8'><title>{html.escape(title)}"
            f"</title><style>{style}</style>{extra_head}</head><body>")
    return "\n".join([head, *parts, "</body></html>"])


def figure_html(png, caption, alt=None):
    """A figure with its PNG inlined and its caption."""
    b64 = base64.b64encode(png).decode()
    esc = html.escape
    return (f"<figure><img alt='{esc(alt or caption)}' src='data:image/png;base64,{b64}'>"
            f"<figcaption>{esc(caption)}</figcaption></figure>")


def table_html(header, rows, attrs=""):
    """A table of ``rows`` under ``header``: cells converted with str and escaped, a
    :class:`Note` as its short form with the whole text one click away."""
    esc = html.escape

    def cell(c):
        return c.html() if isinstance(c, Note) else esc(str(c))
    return (f"<table{attrs}><tr>" + "".join(f"<th>{esc(str(h))}</th>" for h in header) + "</tr>"
            + "".join("<tr>" + "".join(f"<td>{cell(c)}</td>" for c in r) + "</tr>"
                      for r in rows) + "</table>")
