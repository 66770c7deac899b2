"""What a local cluster sets up in its processes: Ctrl-C left to the main process, and quiet
lease refreshes after close. Kept apart from :mod:`scenarios.cluster` so that importing that
module (every ``patternbench`` command does) does not import Dask; this one is imported only
when a local cluster starts.
"""

import logging
import signal
import threading

from distributed.diagnostics.plugin import WorkerPlugin

__all__ = ["IgnoreInterrupt", "LeaseRefreshAfterClose", "quiet_lease_refresh"]


class LeaseRefreshAfterClose(logging.Filter):
    """Drops the error Dask logs when a lock's lease-refresh timer fires after the
    connections closed: a run stopped mid-task (Ctrl-C) closes the cluster while a worker's
    task still holds its claim lock, and nothing is lost but that timer's last call."""

    def filter(self, record):
        exc = record.exc_info[1] if record.exc_info else None
        return not (isinstance(exc, RuntimeError) and "ConnectionPool is closed" in str(exc)
                    and "_refresh_leases" in record.getMessage())


def quiet_lease_refresh():
    """Add :class:`LeaseRefreshAfterClose` to tornado's callback-error log, once."""
    log = logging.getLogger("tornado.application")
    if not any(isinstance(f, LeaseRefreshAfterClose) for f in log.filters):
        log.addFilter(LeaseRefreshAfterClose())


class IgnoreInterrupt(WorkerPlugin):
    """A Dask worker plugin: the local workers ignore SIGINT, and drop the log of a lease
    refresh after close (:class:`LeaseRefreshAfterClose`). Ctrl-C in a terminal reaches
    every process of its group; the main process stops the run and closes the cluster, which
    ends the workers, and each worker would otherwise print its own traceback first."""

    idempotent = True

    def setup(self, worker):
        """Ignore SIGINT in this worker process (signals are set in its main thread only)."""
        if threading.current_thread() is threading.main_thread():
            signal.signal(signal.SIGINT, signal.SIG_IGN)
        quiet_lease_refresh()

    def teardown(self, worker):
        """Nothing to undo: the worker process ends with the cluster."""

    def transition(self, key, start, finish, **kwargs):
        """No task transition matters here."""
