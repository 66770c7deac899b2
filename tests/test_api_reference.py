"""The API reference (docs/api) builds with Sphinx, autodoc and numpydoc, warnings as errors:
a broken docstring, a parameter left undocumented or a Returns section missing on an object
the docs name fails here."""

import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def test_the_api_reference_builds_without_a_warning(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-E",
                           "-b", "html", "-d", str(tmp_path / "doctrees"),
                           str(ROOT / "docs" / "api"), str(tmp_path / "html")],
                          capture_output=True, text=True, cwd=ROOT,
                          env={"MPLBACKEND": "Agg", "PATH": "", "HOME": str(tmp_path)})
    assert proc.returncode == 0, proc.stderr[-4000:]
    page = (tmp_path / "html" / "index.html").read_text()
    for name in ("minimal_psd_riccati", "run_scenario", "lyapunov_verdict", "RungResult"):
        assert name in page
