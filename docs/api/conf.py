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
exclude_patterns = ["_build"]
