"""Sphinx configuration of the API reference (``python -m sphinx -W -b html docs/api OUT``)."""

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[2]))

project = "patternbench"
extensions = ["sphinx.ext.autodoc", "numpydoc"]
html_theme = "alabaster"
autodoc_member_order = "bysource"
autodoc_typehints = "none"
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
# every documented object: a docstring, its parameters documented and none unknown, and a
# Returns section where it returns something
numpydoc_validation_checks = {"GL08", "PR01", "PR02", "RT01"}
# a frozen record documents its fields as Attributes (they are what a reader reads back)
# an enumeration's members are its documentation, not parameters
numpydoc_validation_exclude = {r"Status$"}
numpydoc_validation_overrides = {"PR01": [r"Attributes\n\s*-{3,}"],
                                 "PR02": [r"Attributes\n\s*-{3,}"]}
exclude_patterns = ["_build"]


def _plain_bars(app, what, name, obj, options, lines):
    """The docstrings write math in plain text: a bar is an absolute value or a norm, never
    a reStructuredText substitution."""
    for i, line in enumerate(lines):
        lines[i] = line.replace("|", "\\|")


def setup(app):
    app.connect("autodoc-process-docstring", _plain_bars)
