"""Where the runner's tasks run: a ``concurrent.futures``-style executor on a Dask client.

The analysis code (:mod:`lmi`, :mod:`scenarios.sections`) takes an ``executor``, any object
with ``submit(fn, *args)`` returning a future with ``result()``, or None to run everything
in the calling process. It never asks where a task runs. This module is the runner's
executor: :class:`ClaimingExecutor` submits each task to a Dask worker, and this process
takes a task back (:meth:`Claimable.claim`) where it would otherwise wait for one that no
worker has begun. One Dask lock per task decides which side runs it, so each task runs once
and its result is the same function's either way.
"""

import uuid
import warnings

__all__ = ["ClaimingExecutor", "Claimable", "ClaimingFuture", "submit_task", "task_name"]


def task_name(fn):
    """The name of the function a task runs (that of the function inside a
    ``functools.partial``), for the task's Dask key."""
    fn = getattr(fn, "func", fn)
    return getattr(fn, "__qualname__", type(fn).__name__).replace(".<locals>", "")


def submit_task(client, fn, *args, priority=0, name=None):
    # a section or rung ships its problem and design (tens of MB on the 7 x 7 grids): the
    # size is expected, so Dask's advice to load data through Dask does not apply
    key = f"{name or task_name(fn)}-{uuid.uuid4().hex}"
    with warnings.catch_warnings():
        warnings.filterwarnings("ignore", message="Sending large graph")
        return client.submit(fn, *args, pure=False, priority=priority, key=key)


def unless_claimed(lock_name, fn, *args):
    """A worker's run of ``fn(*args)``, or None where this process claimed it first
    (:class:`Claimable`)."""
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


class Claimable:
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
        self._future = submit_task(client, unless_claimed, name, fn, *args, priority=priority,
                               name=task_name(fn))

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


class ClaimingFuture:
    """A claimable task of the ladder whose :meth:`result`, where it would wait, runs the task
    here if the worker has not begun it, else lets this process claim the ``claimables`` the
    worker has not begun, one at a time while the task is not done (so that the worker, once
    free, takes the others): each the one the worker would take next, by its Dask priority
    (the ladder's rungs before the bracket proof), so that the two share the longer tasks."""

    def __init__(self, task, claimables):
        self._task, self._claimables = task, claimables

    def done(self):
        return self._task.done()

    def result(self):
        if not self._task.done() and not self._task.claim():
            # sorted is stable: within a priority, in the order submitted, as Dask takes them
            for task in sorted(self._claimables, key=lambda t: -t.priority):
                if self._task.done():
                    break
                task.claim()
        return self._task.result()


class ClaimingExecutor:
    """Tasks submitted to a Dask ``client`` at one Dask ``priority``, each claimable by this
    process (:class:`Claimable`), and each future a :class:`ClaimingFuture`.

    Executors made by :meth:`at_priority` share one list of tasks, so that a wait on any of
    them lets this process claim the others in the order the worker would take them.
    """

    def __init__(self, client, priority=0, tasks=None):
        self.client, self.priority = client, priority
        self.tasks = [] if tasks is None else tasks

    def at_priority(self, priority):
        """An executor sharing these tasks whose own tasks have this Dask priority."""
        return ClaimingExecutor(self.client, priority, self.tasks)

    def submit(self, fn, *args):
        task = Claimable(self.client, fn, args, self.priority)
        self.tasks.append(task)
        return ClaimingFuture(task, self.tasks)

    def claim_rest(self):
        """Run here every task no worker has begun (nothing else is left to do here)."""
        for task in self.tasks:
            task.claim()

    def close(self):
        """Close every task's lock (:meth:`Claimable.close`)."""
        for task in self.tasks:
            task.close()
