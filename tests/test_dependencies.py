"""Every third-party module that ocp/, lmi/ and scenarios/ import is a declared dependency."""

import ast
import importlib.metadata as md
import re
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
PACKAGES = ("ocp", "lmi", "scenarios")
#: Imported only where they are known to be present, each behind an ImportError guard.
OPTIONAL = {"IPython": "the demos show figures inline only inside Jupyter"}


def _imported_modules():
    """{top-level module: first file importing it} of every absolute import in the packages."""
    found = {}
    for pkg in PACKAGES:
        for f in sorted((ROOT / pkg).rglob("*.py")):
            for node in ast.walk(ast.parse(f.read_text(), str(f))):
                if isinstance(node, ast.Import):
                    names = [a.name for a in node.names]
                elif isinstance(node, ast.ImportFrom) and node.level == 0:
                    names = [node.module]
                else:
                    continue
                for n in names:
                    found.setdefault(n.split(".")[0], f.relative_to(ROOT))
    return found


def _declared():
    """The distributions [project] dependencies name, extras counted as their own names."""
    with open(ROOT / "pyproject.toml", "rb") as fh:
        deps = tomllib.load(fh)["project"]["dependencies"]
    out = set()
    for d in deps:
        m = re.match(r"\s*([A-Za-z0-9_.-]+)(\[([^\]]*)\])?", d)
        out.add(m.group(1).lower().replace("_", "-"))
        out |= {e.strip().lower() for e in (m.group(3) or "").split(",") if e.strip()}
    return out


def test_every_third_party_import_is_a_declared_dependency():
    declared = _declared()
    dists = md.packages_distributions()
    missing = []
    for mod, where in _imported_modules().items():
        if mod in PACKAGES or mod in sys.stdlib_module_names or mod in OPTIONAL:
            continue
        names = {d.lower().replace("_", "-") for d in dists.get(mod, [mod])}
        if not names & declared:
            missing.append(f"{mod} (imported by {where}; distribution {sorted(names)})")
    assert not missing, "undeclared in [project] dependencies: " + "; ".join(missing)
