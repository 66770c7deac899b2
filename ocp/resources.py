"""Memory: what a section will hold at its peak, against what this machine can give it.

A section whose workspaces would not fit is refused before it allocates anything, with
both numbers in its reason, instead of swapping or being killed. The estimates are upper
bounds in units of the section's dense arrays (:data:`OBSERVER_DENSE_ARRAYS` and the chi
ladder's in m(n+m)-square doubles, the finite horizon's in N-square doubles per interval of
its finest mesh), checked against the peaks that ``benchmarks/section_memory.py``
measures (docs/benchmarks.md). The budget is :data:`MEMORY_FRACTION` of the physical
memory, or of the cgroup's or the Dask worker's limit where that is lower, or
``PATTERNBENCH_MEMORY_BYTES``.
"""

import os
import sys
from pathlib import Path

from .errors import InputError
from .settings import DEFAULTS

__all__ = ["MEMORY_FRACTION", "OBSERVER_DENSE_ARRAYS", "OBSERVER_UNPROVEN_ARRAYS",
           "SECTION_FLOOR_BYTES", "memory_budget_bytes",
           "dense_bytes", "observer_memory_bytes", "horizon_memory_bytes", "memory_refusal",
           "horizon_intervals_within",
           "fit_together"]

#: Share of the machine's memory a run may plan for (the rest: the interpreter, the OS, a
#: Dask worker beside it).
MEMORY_FRACTION = DEFAULTS.memory_fraction
#: The observer section's peak in double arrays of order m(n+m) ...
OBSERVER_DENSE_ARRAYS = DEFAULTS.observer_dense_arrays
#: ... and where its bracket proof is not attempted.
OBSERVER_UNPROVEN_ARRAYS = DEFAULTS.observer_unproven_arrays
#: The finite-horizon section's peak in N x N double arrays per interval of its finest mesh.
HORIZON_ARRAYS_PER_INTERVAL = DEFAULTS.horizon_arrays_per_interval
#: What any section adds before its own arrays.
SECTION_FLOOR_BYTES = DEFAULTS.section_floor_bytes


def _cgroup_limit():
    """The cgroup (v2, then v1) memory limit in bytes, or None where there is none."""
    for f in ("/sys/fs/cgroup/memory.max", "/sys/fs/cgroup/memory/memory.limit_in_bytes"):
        try:
            text = Path(f).read_text().strip()
        except OSError:
            continue
        if text.isdigit() and int(text) < 1 << 60:
            return int(text)
    return None


def _dask_worker_limit():
    """The memory limit of the Dask worker this runs on, in bytes, or None (not on a worker,
    or a worker without one). Its nanny ends the worker near that limit, whatever the
    machine has; Dask is not imported here unless it already is."""
    if "distributed" not in sys.modules:
        return None
    try:
        from distributed import get_worker
        limit = get_worker().memory_manager.memory_limit
    except (ImportError, ValueError, AttributeError):
        return None
    return int(limit) if limit else None


def memory_budget_bytes():
    """(budget in bytes, where it comes from): ``PATTERNBENCH_MEMORY_BYTES`` if set, else
    :data:`MEMORY_FRACTION` of the least of the physical memory, the cgroup's limit and,
    on a Dask worker, that worker's memory limit."""
    env = os.environ.get("PATTERNBENCH_MEMORY_BYTES")
    if env:
        try:
            value = float(env)
        except ValueError:
            value = -1.0
        if not value > 0:
            raise InputError(f"environment variable PATTERNBENCH_MEMORY_BYTES: expected a "
                             f"positive number of bytes, got {env!r}")
        return value, "PATTERNBENCH_MEMORY_BYTES"
    phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    limits = [(phys, "this machine's memory"), (_cgroup_limit(), "the cgroup's memory limit"),
              (_dask_worker_limit(), "this Dask worker's memory limit")]
    total, what = min(((v, w) for v, w in limits if v is not None), key=lambda vw: vw[0])
    return MEMORY_FRACTION * total, (f"{MEMORY_FRACTION:.0%} of {total / 2**30:.1f} GiB, "
                                     f"{what}")


def dense_bytes(count, order):
    """Bytes of ``count`` dense double arrays of order ``order``."""
    return 8.0 * count * order * order


def observer_memory_bytes(problem, proof=True):
    """(bytes, what they are) of the observer section's peak for ``problem``, with its
    bracket proof or (``proof`` False) where that is not attempted."""
    d = problem.m * problem.N
    k = OBSERVER_DENSE_ARRAYS if proof else OBSERVER_UNPROVEN_ARRAYS
    return dense_bytes(k, d), f"{k} dense arrays of order m(n+m) = {d}"


def horizon_memory_bytes(problem, max_intervals):
    """(bytes, what they are) of the finite-horizon section's peak: N x N matrices on each
    of at most ``max_intervals`` intervals of its finest mesh."""
    k = HORIZON_ARRAYS_PER_INTERVAL
    return (max_intervals * dense_bytes(k, problem.N),
            f"{k} arrays of order N = {problem.N} on each of up to {max_intervals} intervals")


def horizon_intervals_within(problem, unrefined):
    """The largest graded mesh (``[horizons] refine_max_intervals``) with which the
    finite-horizon section fits the memory budget alone, or None where not even the
    ``unrefined`` intervals of its meshes before any refinement fit
    (:func:`ocp.optimality.unrefined_max_intervals`)."""
    per_interval = horizon_memory_bytes(problem, 1)[0]
    fit = int((memory_budget_bytes()[0] - SECTION_FLOOR_BYTES) // per_interval)
    return fit if fit >= unrefined else None


def fit_together(*estimates):
    """Whether sections with these estimates (bytes, what they are), each plus
    :data:`SECTION_FLOOR_BYTES`, fit the memory budget at the same time."""
    need = sum(e[0] + SECTION_FLOOR_BYTES for e in estimates)
    return need <= memory_budget_bytes()[0]


def memory_refusal(section, estimate):
    """None where the ``estimate`` (bytes, what they are) of ``section``, plus
    :data:`SECTION_FLOOR_BYTES`, fits the memory budget (:func:`fit_together`), else the
    one-line reason it is refused, with the estimate and the budget."""
    if fit_together(estimate):
        return None
    need, what = estimate
    need += SECTION_FLOOR_BYTES
    budget, source = memory_budget_bytes()
    return (f"the {section} section would need about {need / 2**30:.1f} GiB ({what}), above "
            f"the memory budget of {budget / 2**30:.1f} GiB ({source}), so it was not "
            "started; run it on a machine with more memory")
