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
import uuid
import warnings

from threadpoolctl import threadpool_limits

from lmi.ladder import ladder_memory_bytes
from ocp import clock
from ocp.optimality import REFINE_MAX_INTERVALS
from ocp.resources import fit_together, horizon_memory_bytes, observer_memory_bytes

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


def _task_name(fn):
    """The name of the function a task runs (that of the function inside a
    ``functools.partial``), for the task's Dask key."""
    fn = getattr(fn, "func", fn)
    return getattr(fn, "__qualname__", type(fn).__name__).replace(".<locals>", "")


def _submit(client, fn, *args, priority=0, name=None):
    # a section or rung ships its problem and design (tens of MB on the 7 x 7 grids): the
    # size is expected, so Dask's advice to load data through Dask does not apply
    key = f"{name or _task_name(fn)}-{uuid.uuid4().hex}"
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sending large graph")
        return client.submit(fn, *args, pure=False, priority=priority, key=key)


def _unless_claimed(lock_name, fn, *args):
    """A worker's run of ``fn(*args)``, or None where this process claimed it first
    (:class:`_Claimable`)."""
    from dask.distributed import Lock
    lock = Lock(lock_name)
    if not lock.acquire(blocking=False):
        return None
    try:
        return fn(*args)
    finally:
        # the lease is held for good (the claim is decided), but no longer refreshed: its
        # timer would otherwise outlive the cluster and fail on its closed connections
        lock.refresh_leases = False


class _Claimable:
    """``fn(*args)`` submitted to a Dask worker, which this process takes over (:meth:`claim`)
    if the worker has not begun it by the time this process would otherwise wait: the two
    race for one Dask lock, the worker's task when it starts, this process when it claims.
    Whichever wins runs ``fn``, so the result is the same function's either way."""

    def __init__(self, client, fn, args, priority):
        from dask.distributed import Lock
        self._fn, self._args, self._local = fn, args, None
        self.priority = priority
        name = f"patternbench-claim-{uuid.uuid4().hex}"
        self._lock = Lock(name)
        self._future = _submit(client, _unless_claimed, name, fn, *args, priority=priority,
                               name=_task_name(fn))

    def done(self):
        return self._local is not None or self._future.done()

    def claim(self):
        """Run it here, unless the worker has begun it (or it is done); whether it ran here."""
        if self._local is None and not self._future.done() and self._lock.acquire(
                blocking=False):
            self._future.cancel()
            self._local = (self._fn(*self._args),)
            return True
        return False

    def result(self):
        return self._local[0] if self._local is not None else self._future.result()

    def close(self):
        """Close the task's lock: Dask refreshes a held lease on a timer, which would
        otherwise outlive the client and fail on its closed connections. The winner's lease
        is still held by design (it is what kept the other side from running the task), so
        the scheduler's warning about it says nothing."""
        with warnings.catch_warnings():
            warnings.filterwarnings("ignore", message="Closing semaphore patternbench-claim",
                                    category=RuntimeWarning)
            self._lock.close()


class _ClaimingFuture:
    """A claimable task of the ladder whose :meth:`result`, where it would wait, runs the task
    here if the worker has not begun it, else lets this process claim the ``claimables`` the
    worker has not begun, one at a time while the task is not done (so that the worker, once
    free, takes the others): each the one the worker would take next, by its Dask priority
    (the ladder's rungs before the bracket proof), so that the two share the longer tasks."""

    def __init__(self, task, claimables):
        self._task, self._claimables = task, claimables

    def result(self):
        if not self._task.done() and not self._task.claim():
            # sorted is stable: within a priority, in the order submitted, as Dask takes them
            for task in sorted(self._claimables, key=lambda t: -t.priority):
                if self._task.done():
                    break
                task.claim()
        return self._task.result()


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


def _observer_and_chi(sc, core, sections, progress, timed, limits, elsewhere, client, future,
                      claimables):
    """The observer and chi sections of :func:`run_scenario`, with the ladder's tasks
    claimable from the worker (kept in ``claimables``)."""
    observer = chi = None
    want_obs = "observer" in sections or "chi" in sections
    with limits:
        if want_obs:
            observer = timed("observer", observer_section, sc, core, progress, elsewhere)
        if "chi" in sections:
            # the worker takes the ladder's tasks after the finite-horizon section and
            # before the bracket proof (lower priority), while the other rungs run here;
            # where this process would wait for a task, it runs that task itself if the
            # worker has not begun it, else another task the worker has not begun
            def submit(fn):
                task = _Claimable(client, fn, (), 0)
                claimables.append(task)
                return _ClaimingFuture(task, claimables)
            chi = timed("chi", chi_section, sc, core, observer, progress,
                        None if future is None else submit)
        for task in claimables:   # ends the worker has not begun: nothing else is left here
            task.claim()
        if observer is not None and observer.pending:
            progress("waiting for the bracket proof")
            observer = settle_observer(observer)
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
    future, limits, elsewhere, claimables = None, contextlib.nullcontext(), None, []
    if want_fh and want_obs and client is not None and _fit_side_by_side(sc):
        progress("finite horizon: on a Dask worker, alongside the observer and chi sections")
        # claimable: where no worker has begun it when the rest is done, it runs here
        future = _Claimable(client, _timed_section,
                            (finite_horizon_section, sc, core, no_progress, refine), 0)
        # one BLAS thread here while the worker runs: OpenBLAS threads spin while they wait,
        # so more threads than cores slow the observer section down
        limits = threadpool_limits(1)
        if _fit_proof_beside_ladder(sc):
            def elsewhere(fn, *args):
                task = _Claimable(client, fn, args, BRACKET_PRIORITY)
                claimables.append(task)
                return task
    try:
        observer, chi = _observer_and_chi(sc, core, sections, progress, timed, limits,
                                          elsewhere, client, future, claimables)
    finally:
        for task in claimables:
            task.close()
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
