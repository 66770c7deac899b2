"""The runner: orders the analysis sections of a scenario into one :class:`RunResult`."""

import time

from .records import SECTIONS, RunResult, run_to_dict
from .sections import chi_section, core_section, finite_horizon_section, observer_section

__all__ = ["run_scenario", "SECTIONS", "run_to_dict"]


def _quiet(_msg):
    pass


def run_scenario(sc, sections=SECTIONS, progress=_quiet, refine=True):
    """Run the requested sections of a scenario (``core`` always runs first).

    The chi ladder needs the observer's design, so ``chi`` runs the observer section
    too; its records are then part of the result.

    Returns
    -------
    RunResult
        ``seconds`` holds each section's wall time.
    """
    t_start = time.perf_counter()
    seconds = {}

    def timed(name, fn):
        t0 = time.perf_counter()
        out = fn()
        seconds[name] = time.perf_counter() - t0
        return out

    core = timed("core", lambda: core_section(sc, progress))
    observer = chi = fh = None
    if "observer" in sections or "chi" in sections:
        observer = timed("observer", lambda: observer_section(sc, core, progress))
    if "chi" in sections:
        chi = timed("chi", lambda: chi_section(sc, core, observer, progress))
    if "finite_horizon" in sections:
        fh = timed("finite_horizon", lambda: finite_horizon_section(sc, core, progress, refine))
    return RunResult(sc.name, sc.path, sc.description, core,
                     observer if "observer" in sections else None, chi, fh, seconds,
                     time.perf_counter() - t_start)
