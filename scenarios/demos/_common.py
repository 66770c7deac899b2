"""Shared helpers of the teaching demos: figure output that works in Jupyter and headless."""

from pathlib import Path

import matplotlib.pyplot as plt

__all__ = ["save", "in_notebook"]


def in_notebook():
    try:
        from IPython import get_ipython
    except ImportError:
        return False
    shell = get_ipython()
    return shell is not None and shell.__class__.__name__ == "ZMQInteractiveShell"


def save(fig, outdir, name):
    """Write ``fig`` to OUTDIR/NAME (PNG); in Jupyter it is also shown inline."""
    path = Path(outdir) / name
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100, bbox_inches="tight")
    if in_notebook():
        plt.show()
    else:
        plt.close(fig)
    return path
