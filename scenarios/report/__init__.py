"""Reports: they render records, never recompute them.

- :mod:`~scenarios.report.figures`: the figures of a run;
- :mod:`~scenarios.report.claims`: the paper's claims against the run, with their verdicts;
- :mod:`~scenarios.report.run_report`: report.md, report.html and ``patternbench compare``;
- :mod:`~scenarios.report.study_report`, :mod:`~scenarios.report.leaders_report`: the pages
  of ``patternbench study`` and ``patternbench leaders``.
"""

from .claims import agrees_with_printed, claims_table
from .figures import make_figures, trajectories
from .leaders_report import render_leaders_html
from .run_report import format_comparison, render_html, render_markdown
from .study_report import render_study_html, study_figures

__all__ = ["make_figures", "trajectories", "claims_table", "agrees_with_printed",
           "format_comparison", "render_markdown", "render_html", "render_study_html",
           "study_figures", "render_leaders_html"]
