"""Dask clients for the workbench: a local cluster by default, or an existing scheduler.

A local cluster binds 127.0.0.1 only. A scheduler that others can reach must speak TLS: a
plain-TCP Dask scheduler runs whatever code any client that reaches its port sends it.
:func:`tls_security` builds the ``distributed.Security`` of ``--tls-ca-file``,
``--tls-cert`` and ``--tls-key`` (named as ``dask scheduler`` and ``dask worker`` name
them); without them Dask's own configuration (``distributed.comm.tls.*``) applies. Bad
options raise one :class:`ClusterError`; a scheduler that does not answer, one
:class:`ClusterConnectionError`. Each says what is wrong and which option to set.
"""

import logging
import os
import ssl
import sys
import threading
from pathlib import Path

from ocp import clock
from ocp.errors import ConnectionFailure, InputError, LocatedError


__all__ = ["dask_client", "close_client", "warm_up", "warm_up_worker", "tls_security",
           "scheduler_worker_ttl",
           "ClusterError", "ClusterConnectionError", "CONNECT_TIMEOUT", "TLS_OPTIONS"]

#: BLAS and OpenMP pinned to one thread in every local worker: the workers are the
#: parallelism, and a shared machine's cores are not oversubscribed.
_PINNED = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS")

#: How long a client tries to reach a given scheduler (Dask retries within it).
CONNECT_TIMEOUT = "20s"
#: How long the workers of a local cluster that does not wait for them may take to join
#: before Dask's setting for their start is restored (seconds).
WORKERS_JOIN_TIMEOUT = 120

#: The command-line options and the Security fields they set.
TLS_OPTIONS = {"--tls-ca-file": "tls_ca_file", "--tls-cert": "tls_client_cert",
               "--tls-key": "tls_client_key"}


class ClusterError(LocatedError, InputError):
    """The cluster options cannot be used (a missing or invalid TLS file, a mismatched
    address); the message says how to fix them."""


class ClusterConnectionError(LocatedError, ConnectionFailure):
    """No scheduler answered at ``--scheduler``, or it refused the connection; the message
    says what to check."""


def tls_security(ca_file=None, cert=None, key=None, where="--scheduler"):
    """``distributed.Security`` with encryption required, from the three files, or None when
    none is given (Dask's configuration then applies).

    Raises
    ------
    ClusterError
        Only some of the three are given, or one is not a readable file.
    """
    given = {"--tls-ca-file": ca_file, "--tls-cert": cert, "--tls-key": key}
    if not any(given.values()):
        return None
    missing = [k for k, v in given.items() if not v]
    if missing:
        raise ClusterError(where, missing[0], "TLS needs all three of --tls-ca-file (the CA that "
                           "signed the scheduler's certificate), --tls-cert and --tls-key (this "
                           "client's certificate and key)")
    for opt, path in given.items():
        if not Path(path).is_file():
            raise ClusterError(path, opt, "no such file")
    ctx = ssl.create_default_context(ssl.Purpose.SERVER_AUTH)
    try:
        ctx.load_verify_locations(cafile=str(ca_file))
    except (ssl.SSLError, ValueError) as exc:
        raise ClusterError(ca_file, "--tls-ca-file", f"not a PEM CA certificate ({exc})") from None
    try:
        ctx.load_cert_chain(str(cert), str(key))
    except ssl.SSLError as exc:
        raise ClusterError(key, "--tls-key", "does not belong to --tls-cert, or is not a PEM "
                           f"key ({exc.reason or exc}): give the key of that certificate") from None
    for opt, path in (("--tls-cert", cert), ("--tls-ca-file", ca_file)):
        _check_validity(path, opt)
    from distributed import Security
    return Security(require_encryption=True,
                    **{TLS_OPTIONS[opt]: str(path) for opt, path in given.items()})


def _check_validity(path, opt):
    """A certificate outside its validity period is refused here, before the scheduler would
    drop the connection without saying why."""
    import time
    try:
        info = ssl._ssl._test_decode_cert(str(path))   # the ssl module's own PEM reader
    except (AttributeError, ssl.SSLError, OSError):
        return
    now = time.time()
    if "notAfter" in info and ssl.cert_time_to_seconds(info["notAfter"]) < now:
        raise ClusterError(path, opt, f"the certificate expired on {info['notAfter']}: renew it")
    if "notBefore" in info and ssl.cert_time_to_seconds(info["notBefore"]) > now:
        raise ClusterError(path, opt, f"the certificate is not valid before {info['notBefore']}")


def _dask_tls_configured():
    import dask
    return bool(dask.config.get("distributed.comm.tls.ca-file", None))


def _ssl_reason(exc):
    """The first ssl error in ``exc``'s chain (Dask wraps it in its connection errors)."""
    seen = set()
    while exc is not None and id(exc) not in seen:
        seen.add(id(exc))
        if isinstance(exc, ssl.SSLError):
            return exc
        exc = exc.__cause__ or exc.__context__
    return None


def _connect_error(scheduler, security, exc):
    """One sentence for a failed connection to ``scheduler``, naming the option to set."""
    tls = scheduler.startswith("tls://")
    err = _ssl_reason(exc)
    text = str(getattr(err, "verify_message", "") or err or "").lower()
    if err is not None and "expired" in text:
        return ("a certificate has expired (the scheduler's, or --tls-cert): renew it and "
                "connect again")
    if err is not None and ("hostname mismatch" in text or "ip address mismatch" in text):
        return (f"the scheduler's certificate does not name the host of {scheduler}: connect "
                "by a name or address the certificate carries")
    if err is not None and isinstance(err, ssl.SSLCertVerificationError):
        return ("the scheduler's certificate is not signed by the CA in --tls-ca-file: give "
                "the CA that signed it")
    if err is not None:
        return (f"the scheduler refused this client's certificate ({err.reason or err}): give "
                "--tls-cert and --tls-key signed by a CA the scheduler trusts, and not expired")
    if tls:
        return (f"no Dask scheduler answered TLS at {scheduler} within {CONNECT_TIMEOUT} ({exc}); "
                "check the address and --tls-ca-file, --tls-cert, --tls-key")
    return (f"no Dask scheduler answered at {scheduler} within {CONNECT_TIMEOUT}; if it uses "
            "TLS, connect to tls://HOST:PORT with --tls-ca-file, --tls-cert and --tls-key")


def connect(scheduler, security=None):
    """A ``Client`` of the running scheduler at ``scheduler``.

    Raises
    ------
    ClusterError
        The options do not fit the address.
    ClusterConnectionError
        No scheduler answered, or the TLS handshake failed.
    """
    from dask.distributed import Client
    if scheduler.startswith("tls://") and security is None and not _dask_tls_configured():
        raise ClusterError(scheduler, "--scheduler", "a tls:// scheduler needs credentials: "
                           "give --tls-ca-file, --tls-cert and --tls-key (or set Dask's "
                           "distributed.comm.tls configuration)")
    if security is not None and not scheduler.startswith("tls://"):
        raise ClusterError(scheduler, "--scheduler", "--tls-* options are given, so the address "
                           "must be tls://HOST:PORT")
    try:
        client = Client(scheduler, security=security, timeout=CONNECT_TIMEOUT)
    except Exception as exc:   # noqa: BLE001 - every way a connection fails is one message
        raise ClusterConnectionError(scheduler, "--scheduler",
                                     _connect_error(scheduler, security, exc)) from None
    ttl = scheduler_worker_ttl(client)
    if ttl:
        print(f"note: the scheduler at {scheduler} drops a worker whose heartbeat is {ttl:g} s "
              "late (distributed.scheduler.worker-ttl); a long dense eigenvalue problem holds "
              "the GIL that long on large grids: start the scheduler with "
              "DASK_DISTRIBUTED__SCHEDULER__WORKER_TTL=None", file=sys.stderr)
    return client


def scheduler_worker_ttl(client):
    """The scheduler's worker-ttl in seconds (None when off, or when it does not say)."""
    try:
        return client.run_on_scheduler(_worker_ttl)
    except Exception:   # noqa: BLE001 - a scheduler that refuses to run it: nothing to say
        return None


def _worker_ttl(dask_scheduler):
    return dask_scheduler.worker_ttl


class _WorkerRestarts(logging.Handler):
    """One line on stderr when a local worker's nanny restarts it, with the exit it saw.

    The local cluster silences Dask's own logs below ERROR. A worker that dies is restarted
    by its nanny, and its task sent again; the nanny logs the exit at INFO and the restart
    at WARNING. Only a restart is reported: a cluster that closes ends its workers too, and
    says nothing then."""

    def __init__(self):
        super().__init__(logging.INFO)
        self.exit = None

    def emit(self, record):
        msg = record.getMessage()
        if msg.startswith("Worker process"):
            self.exit = msg
        elif msg.startswith("Restarting worker"):
            print(f"patternbench: a local Dask worker died ({self.exit or 'no exit seen'}); "
                  "its nanny restarts it and its task is sent again", file=sys.stderr,
                  flush=True)
            self.exit = None


def _report_worker_restarts():
    """Attach :class:`_WorkerRestarts` to Dask's nanny logger, once per process."""
    log = logging.getLogger("distributed.nanny")
    if not any(isinstance(h, _WorkerRestarts) for h in log.handlers):
        log.addHandler(_WorkerRestarts())


def dask_client(scheduler=None, workers=None, security=None, wait=True):
    """(client, cluster): connected to ``scheduler`` (with ``security``, see
    :func:`tls_security`), else on a new LocalCluster of ``workers`` process workers (one
    thread each, BLAS pinned, bound to 127.0.0.1); cluster is None for a given scheduler.
    ``wait`` False returns as soon as the local scheduler is up, the workers joining while
    the caller works (its tasks must then be claimable, so that none waits on a worker that
    has not come)."""
    import dask
    from dask.distributed import Client, LocalCluster
    if scheduler:
        return connect(scheduler, security), None
    if security is not None:
        raise ClusterError("--tls-ca-file", "--scheduler", "TLS options are for a running "
                           "scheduler; the local cluster binds 127.0.0.1 only")
    env = {k: "1" for k in _PINNED}
    env["MPLBACKEND"] = "Agg"
    # Dask starts its workers with MALLOC_TRIM_THRESHOLD_=65536 (to return memory to the
    # system); an explicit threshold also switches off glibc's adaptive mmap threshold, so
    # every temporary array above 128 kB is mapped and unmapped again, and the workbench's
    # numerical loops, which allocate such temporaries at every step, page-fault at every
    # step: about twice their time in a process without it. Unset, glibc's defaults apply.
    # A nanny reads that setting when it is made: workers that join later (``wait`` False)
    # need it held until they are up.
    #
    # The scheduler drops a worker whose heartbeat is late by worker-ttl (5 minutes), and its
    # nanny restarts it, losing the task. scipy's LAPACK wrappers (eig, schur, trsyl) hold
    # the GIL, so one long dense call silences the heartbeat of a worker that is computing;
    # the task, sent again, would meet the same fate. A local worker that dies is seen by its
    # nanny, so nothing needs that clock: it is off, and no result depends on the time.
    held = dask.config.set({"distributed.nanny.pre-spawn-environ.MALLOC_TRIM_THRESHOLD_": None,
                            "distributed.scheduler.worker-ttl": None})
    n = workers or os.cpu_count() or 1
    try:
        # no dashboard; the scheduler's own HTTP routes (health, metrics) on a free loopback
        # port, so that a second cluster on this machine does not contend for 8787
        cluster = LocalCluster(n_workers=n if wait else 0, threads_per_worker=1,
                               processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": "127.0.0.1:0"},
                               silence_logs=logging.ERROR, env=env)
        from .worker_setup import IgnoreInterrupt, quiet_lease_refresh
        quiet_lease_refresh()
        _report_worker_restarts()
        client = Client(cluster)
        client.register_plugin(IgnoreInterrupt(), name="patternbench-ignore-sigint")
    except BaseException:
        held.__exit__(None, None, None)
        raise
    if wait:
        held.__exit__(None, None, None)
    else:
        cluster.scale(n)
        threading.Thread(target=_release_when_up, args=(client, n, held), daemon=True,
                         name="patternbench-workers-joining").start()
    return client, cluster


def _release_when_up(client, n, held):
    """Restore the Dask setting ``held`` once ``n`` workers have joined ``client`` (or it
    closed, or they did not come within :data:`WORKERS_JOIN_TIMEOUT`)."""
    try:
        client.wait_for_workers(n, timeout=WORKERS_JOIN_TIMEOUT)
    except Exception:   # noqa: BLE001 - the run goes on without them: its tasks are claimable
        pass
    finally:
        held.__exit__(None, None, None)


def close_client(client, cluster):
    """Close what :func:`dask_client` opened (a given scheduler is left running)."""
    client.close()
    if cluster is not None:
        cluster.close()


def warm_up_worker():
    """Import the workbench and run one small scenario's core section on this process: the
    one-time costs (imports, BLAS and plugin start-up, first-call caches) that would otherwise
    land in the first task's seconds. Returns its seconds."""
    t0 = clock.now()
    from threadpoolctl import threadpool_limits

    from .loader import load_scenario
    from .runner import run_scenario
    with threadpool_limits(limits=1):
        run_scenario(load_scenario("path_5"), sections=("core",))
    return clock.now() - t0


def warm_up(client):
    """Run :func:`warm_up_worker` once on every worker of ``client``; returns {worker address:
    seconds}, reported once by the caller so that a task's seconds are its compute alone."""
    return client.run(warm_up_worker)
