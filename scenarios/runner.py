"""The runner: orders the analysis sections of a scenario into one :class:`RunResult`.

The finite-horizon section needs only the core section, and the observer and chi
sections need nothing of it: given a Dask client, the runner submits it to a worker as
soon as the core section is done, one task per horizon, and runs the observer and chi
sections meanwhile. The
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
import functools

from threadpoolctl import threadpool_limits

from lmi.ladder import ladder_memory_bytes
from ocp import clock
from ocp.optimality import HorizonStudy
from ocp.resources import fit_together, horizon_memory_bytes

from .executor import ClaimingExecutor
from .records import SECTIONS, RunResult, run_to_dict
from .sections import (chi_section, core_section, finite_horizon_of, finite_horizon_section,
                       finite_horizon_tasks, no_progress, observer_estimate, observer_section,
                       settle_observer)

__all__ = ["run_scenario", "SECTIONS", "run_to_dict"]


def _timed_section(fn, *args):
    t0 = clock.now()
    out = fn(*args)
    return out, clock.now() - t0


#: Dask priority of the observer's bracket proof on the worker: below the chi ladder's
#: rungs (priority 0), which the chi section waits for, while nothing waits for the proof.
BRACKET_PRIORITY = -1
#: Dask priority of the finite-horizon section's horizons: as the bracket proof's, since
#: only the end of the run waits for them (they are submitted first, so the worker begins
#: with one of them while the observer section runs here).
HORIZON_PRIORITY = BRACKET_PRIORITY


def _part(future, spent):
    """A horizon task's part; its seconds are added to ``spent``."""
    part, seconds = future.result()
    spent.append(seconds)
    return part


def _fit_side_by_side(sc):
    """Whether the finite-horizon section and the larger of the observer and chi sections
    fit the memory budget together (:mod:`ocp.resources`); if not, they run one after the
    other, each checked against the budget alone."""
    pr = sc.problem
    larger = max(observer_estimate(pr), ladder_memory_bytes(pr, sc.lmi))
    return fit_together(horizon_memory_bytes(pr, sc.horizons.refine_max_intervals), larger)


def _fit_proof_beside_ladder(sc):
    """Whether the observer section (its bracket proof, on the worker) and the chi ladder
    fit the memory budget together; if not, the proof runs in the observer section."""
    pr = sc.problem
    return fit_together(observer_estimate(pr), ladder_memory_bytes(pr, sc.lmi))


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
    sc : Scenario
        From :func:`scenarios.load_scenario`.
    sections : tuple of str
        Any of ``core``, ``observer``, ``chi`` and ``finite_horizon``.
    progress : callable
        Called with one line of text as each step begins.
    refine : bool
        Refine shooting on graded meshes (:func:`ocp.optimality.finite_horizon_study`).
    client : dask.distributed.Client, optional
        Runs the finite-horizon section (a task per horizon), the chi ladder's per-leader
        co-design and consensus rung, and the observer's bracket proof on its workers,
        concurrently with the observer and chi sections (only when both kinds are requested,
        and only when their memory estimates fit the budget together).

    Returns
    -------
    RunResult
        ``seconds`` holds each section's wall time (the sum of its horizons' for the
        finite-horizon section run beside the others;
        the observer's in this process, without its bracket proof when that ran on the
        worker: the proof's own seconds are in its record).

    Examples
    --------
    >>> from scenarios import load_scenario
    >>> run = run_scenario(load_scenario("path_5"), sections=("core",))
    >>> run.core.riccati.relative_residual < 1e-10
    True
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
    horizons, limits, ladder, proof = None, contextlib.nullcontext(), None, None
    if want_fh and want_obs and client is not None and _fit_side_by_side(sc):
        ladder = ClaimingExecutor(client)
        tasks = finite_horizon_tasks(sc, core, no_progress, refine)
        # a settled record (not applicable, refused) is made again, in order, at the end
        if not isinstance(tasks, HorizonStudy):
            progress("finite horizon: on a Dask worker, alongside the observer and chi sections")
            # one task per horizon, each claimable: where this process would wait for the
            # ladder, it takes those no worker has begun, so the two share the section
            on_worker = ladder.at_priority(HORIZON_PRIORITY)
            horizons = [on_worker.submit(_timed_section, task) for task in tasks]
        # one BLAS thread here while the worker runs: OpenBLAS threads spin while they wait,
        # so more threads than cores slow the observer section down
        limits = threadpool_limits(1)
        if _fit_proof_beside_ladder(sc):
            proof = ladder.at_priority(BRACKET_PRIORITY)
    try:
        observer, chi = _observer_and_chi(sc, core, sections, progress, timed, limits, proof,
                                          ladder)
        if horizons is not None:
            if not all(h.done() for h in horizons):
                progress("waiting for the finite-horizon section")
            spent = []
            fh = finite_horizon_of(sc, core, [functools.partial(_part, h, spent)
                                              for h in horizons])
            seconds["finite_horizon"] = sum(spent)
    finally:
        if ladder is not None:
            ladder.close()
    if want_fh and fh is None:
        fh = timed("finite_horizon", finite_horizon_section, sc, core, progress, refine)
    return RunResult(sc.name, sc.path, sc.description, core,
                     observer if "observer" in sections else None, chi, fh, seconds,
                     clock.now() - t_start)
