"""Shared helpers of the teaching demos: figure output that works in Jupyter and headless."""

from pathlib import Path

import matplotlib.pyplot as plt

__all__ = ["save", "in_notebook", "trajectory_figure"]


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
    if in_notebook():   # the saved PNG, shown inline whatever the matplotlib backend
        from IPython.display import Image, display
        display(Image(filename=str(path)))
    plt.close(fig)
    return path


def trajectory_figure(t, x, p, label, title, outdir, name):
    """Agent states against time with the target levels +-p dashed; saved as OUTDIR/NAME."""
    fig, ax = plt.subplots(figsize=(6, 3.6))
    ax.plot(t, x, lw=0.8)
    ax.axhline(p, color="k", ls="--", lw=1, label=label)
    ax.axhline(-p, color="k", ls="--", lw=1)
    ax.set_xlabel("time t")
    ax.set_ylabel("agent states x_i(t)")
    ax.set_title(title)
    ax.legend(fontsize=8)
    return save(fig, outdir, name)
