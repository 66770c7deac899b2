"""What every benchmark shares: the machine stamp, medians and the JSON it writes for the docs.

A benchmark's ``--json FILE`` writes ``{"meta": ..., "rows": [...]}``; ``meta`` says when,
where and by which command the rows were measured. The committed files live in
``docs/data/bench/`` and :mod:`benchmarks.render_docs` renders them into the docs.
"""

import json
import os
import platform
import statistics
import sys
import time
from datetime import date
from pathlib import Path

__all__ = ["machine_meta", "write_rows", "median_seconds"]


def machine_meta(command=None):
    """Date, machine, cores, Python, numpy/scipy versions and the command line."""
    import numpy
    import scipy
    return {"date": date.today().isoformat(), "machine": platform.machine(),
            "cores": os.cpu_count(), "python": platform.python_version(),
            "numpy": numpy.__version__, "scipy": scipy.__version__,
            "command": command or "python -m benchmarks." + Path(sys.argv[0]).stem + " "
            + " ".join(sys.argv[1:])}


def write_rows(path, rows, **extra):
    """Write ``{"meta": machine_meta(), "rows": rows, **extra}`` to ``path`` atomically."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps({"meta": machine_meta(), "rows": rows, **extra}, indent=1,
                              default=float) + "\n")
    os.replace(tmp, path)


def median_seconds(fn, repeat):
    """(median seconds over ``repeat`` calls, the last call's value)."""
    ts, out = [], None
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        ts.append(time.perf_counter() - t0)
    return float(statistics.median(ts)), out
