"""The runner: orders the analysis sections of a scenario into one :class:`RunResult`.

The finite-horizon section needs only the core section, and the observer and chi
sections need nothing of it: given a Dask client, the runner submits it to a worker as
soon as the core section is done and runs the observer and chi sections meanwhile. The
chi ladder's per-leader co-design and consensus Lyapunov rung, independent of its other
rungs, follow it on the worker, and so does the observer's bracket proof, which the chi
ladder does not need: it is submitted at a lower priority, so the worker takes the chi
ladder's tasks first, and collected after the chi section. Its two ends are two tasks.
Where this process would wait for a rung that the worker has not begun, it runs the rung
itself; where it would wait for one the worker has begun (or for the proof), it runs
the tasks the worker has not begun itself, one at a time while it waits. One Dask lock per
task decides which side runs it. The records are the same either way (up to the rounding of
the BLAS thread count).
"""

import contextlib

from threadpoolctl import threadpool_limits

from lmi.ladder import ladder_memory_bytes
from ocp import clock
from ocp.optimality import REFINE_MAX_INTERVALS
from ocp.resources import fit_together, horizon_memory_bytes, observer_memory_bytes

from .executor import Claimable, ClaimingExecutor
from .records import SECTIONS, RunResult, run_to_dict
from .sections import (chi_section, core_section, finite_horizon_section, no_progress,
                       observer_section, settle_observer)

__all__ = ["run_scenario", "SECTIONS", "run_to_dict"]


def _timed_section(fn, *args):
    t0 = clock.now()
    out = fn(*args)
    return out, clock.now() - t0


#: Dask priority of the observer's bracket proof on the worker: below the chi ladder's
#: rungs (priority 0), which the chi section waits for, while nothing waits for the proof.
BRACKET_PRIORITY = -1


def _fit_side_by_side(sc):
    """Whether the finite-horizon section and the larger of the observer and chi sections
    fit the memory budget together (:mod:`ocp.resources`); if not, they run one after the
    other, each checked against the budget alone."""
    pr = sc.problem
    larger = max(observer_memory_bytes(pr), ladder_memory_bytes(pr, sc.lmi))
    return fit_together(horizon_memory_bytes(pr, REFINE_MAX_INTERVALS), larger)


def _fit_proof_beside_ladder(sc):
    """Whether the observer section (its bracket proof, on the worker) and the chi ladder
    fit the memory budget together; if not, the proof runs in the observer section."""
    pr = sc.problem
    return fit_together(observer_memory_bytes(pr), ladder_memory_bytes(pr, sc.lmi))


def _observer_and_chi(sc, core, sections, progress, timed, limits, proof_executor,
                      ladder_executor):
    """The observer and chi sections of :func:`run_scenario`, the bracket proof's tasks and the
    ladder's handed to their executors (None: run here)."""
    observer = chi = None
    want_obs = "observer" in sections or "chi" in sections
    with limits:
        if want_obs:
            observer = timed("observer", observer_section, sc, core, progress, proof_executor)
        if "chi" in sections:
            # the worker takes the ladder's tasks after the finite-horizon section and
            # before the bracket proof (lower priority), while the other rungs run here;
            # where this process would wait for a task, it runs that task itself if the
            # worker has not begun it, else another task the worker has not begun
            chi = timed("chi", chi_section, sc, core, observer, progress, ladder_executor)
        for executor in {id(e): e for e in (proof_executor, ladder_executor) if e}.values():
            executor.claim_rest()   # tasks no worker has begun: nothing else is left here
        if observer is not None and observer.pending:
            progress("waiting for the bracket proof")
        observer = settle_observer(sc, observer, chi, progress)
    return observer, chi


def run_scenario(sc, sections=SECTIONS, progress=no_progress, refine=True, client=None):
    """Run the requested sections of a scenario (``core`` always runs first).

    The chi ladder needs the observer's design, so ``chi`` runs the observer section
    too; its records are then part of the result.

    Parameters
    ----------
    client : dask.distributed.Client, optional
        Runs the finite-horizon section, then the chi ladder's per-leader co-design and
        consensus rung, then the observer's bracket proof, on its workers, concurrently with
        the observer and chi sections (only when both kinds are requested, and only when
        their memory estimates fit the budget together).

    Returns
    -------
    RunResult
        ``seconds`` holds each section's wall time (the worker's, for a section run there;
        the observer's in this process, without its bracket proof when that ran on the
        worker: the proof's own seconds are in its record).
    """
    t_start = clock.now()
    seconds = {}

    def timed(name, fn, *args):
        out, seconds[name] = _timed_section(fn, *args)
        return out

    core = timed("core", core_section, sc, progress)
    observer = chi = fh = None
    want_fh = "finite_horizon" in sections
    want_obs = "observer" in sections or "chi" in sections
    future, limits, ladder, proof = None, contextlib.nullcontext(), None, None
    if want_fh and want_obs and client is not None and _fit_side_by_side(sc):
        progress("finite horizon: on a Dask worker, alongside the observer and chi sections")
        # claimable: where no worker has begun it when the rest is done, it runs here
        future = Claimable(client, _timed_section,
                           (finite_horizon_section, sc, core, no_progress, refine), 0)
        # one BLAS thread here while the worker runs: OpenBLAS threads spin while they wait,
        # so more threads than cores slow the observer section down
        limits = threadpool_limits(1)
        ladder = ClaimingExecutor(client)
        if _fit_proof_beside_ladder(sc):
            proof = ladder.at_priority(BRACKET_PRIORITY)
    try:
        observer, chi = _observer_and_chi(sc, core, sections, progress, timed, limits, proof,
                                          ladder)
    finally:
        if ladder is not None:
            ladder.close()
    if future is not None:
        try:
            if not future.claim():
                progress("waiting for the finite-horizon section")
            fh, seconds["finite_horizon"] = future.result()
        finally:
            future.close()
    elif want_fh:
        fh = timed("finite_horizon", finite_horizon_section, sc, core, progress, refine)
    return RunResult(sc.name, sc.path, sc.description, core,
                     observer if "observer" in sections else None, chi, fh, seconds,
                     clock.now() - t_start)
