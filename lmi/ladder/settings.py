"""The ladder's settings (the scenario's ``[lmi]`` table) and its memory estimate."""

from dataclasses import dataclass

from ocp.resources import dense_bytes
from ocp.settings import DEFAULTS

from ..interior.codesign_barrier import barrier_workspace_bytes, newton_fits
from ..proofs.definite import CONGRUENCE_MAX_DIM

__all__ = ["LadderSettings", "ladder_memory_bytes", "CHI_DENSE_ARRAYS", "CHI_UNESCALATED_ARRAYS",
           "CHAIN_MARGIN"]

#: The ladder's peak in dense double arrays of order m(n+m) (:func:`ladder_memory_bytes`).
CHI_DENSE_ARRAYS = DEFAULTS.chi_dense_arrays
#: ... and above the order to which its proofs escalate to the congruence stage.
CHI_UNESCALATED_ARRAYS = DEFAULTS.chi_unescalated_arrays

#: Relative distance above a design's exact (bisected) threshold from which its chain starts.
CHAIN_MARGIN = DEFAULTS.chain_margin


@dataclass(frozen=True)
class LadderSettings:
    """Which rungs run, and the limits they run under (the scenario's ``[lmi]`` table).

    Attributes
    ----------
    enabled, codesign, chain : bool
        Whether the ladder, its co-designs and its chains run.
    max_size : int
        Largest m(n+m) of the rungs Clarabel solves.
    codesign_solver, lmi_solver : str
        The co-designs' and the one-variable LMIs' solvers ("auto": by structure).
    codesign_gflop : float
        Work budget of each co-design, in estimated Gflop of its Newton systems.
    chain_max_size, chain_links, split_chain_links : int
        Largest m(n+m) of a chain; most links of a modal chain and of a split chain.
    codesign_seconds, chain_seconds, split_chain_seconds : float or None
        The user's opt-in wall-clock limits (None: none).
    """

    enabled: bool = True
    codesign: bool = True
    #: largest m(n+m) of the rungs solved by Clarabel (its dense PSD-cone KKT grows with the
    #: square of the svec dimension); the fixed-T LMI, posed on the (m-1)(n+m) Schur
    #: complement, is given twice this. The barrier's and CVXOPT's rungs are attempted at
    #: every size.
    max_size: int = 64
    #: solver of the co-designs: "auto" (by structure: the barrier method), "barrier" or
    #: "clarabel" (:mod:`lmi.interior.solvers`)
    codesign_solver: str = "auto"
    #: work budget of each co-design by the interior points: the estimated Gflop of their
    #: Newton systems (:func:`lmi.interior.codesign_barrier.newton_flops`), shared by its solves; a
    #: path it stops ends at a strictly feasible iterate, certified or not, and the reason
    #: says so. Counted, not timed, so the same on every machine
    codesign_gflop: float = 300.0
    #: the user's opt-in wall-clock limit of each co-design, in seconds (None: none)
    codesign_seconds: float = None
    #: solver of the one-variable LMIs (Schur, fixed T): "auto" (by structure: the interior
    #: point in one variable), "barrier", "cvxopt", "clarabel" or "scs" (:mod:`lmi.interior.solvers`)
    lmi_solver: str = "auto"
    chain: bool = True
    #: largest m(n+m) of the Lyapunov chains (each link is an eigendecomposition of W; the
    #: default attempts every bundled size, bounded by ``chain_links``)
    chain_max_size: int = 5000
    #: most links of each modal chain (:mod:`lmi.chains.chain`)
    chain_links: int = 400
    #: the user's opt-in wall-clock limit of each modal chain, in seconds (None: none)
    chain_seconds: float = None
    #: the user's opt-in wall-clock limit shared by the chains built in the slow-fast split's
    #: coordinates (:mod:`lmi.chains.split_chain`), in seconds (None: none); where the modal chain
    #: verifies nothing, they are built down from the tail, the paper's T first, each link
    #: lowering the certified chi
    split_chain_seconds: float = None
    #: most links of each such chain: the bound that decides where it stops, the same on
    #: every machine (a chain whose floor lies more links away is not begun)
    split_chain_links: int = 16


def ladder_memory_bytes(problem, settings=LadderSettings()):
    """(bytes, what they are) of the ladder's peak: :data:`CHI_DENSE_ARRAYS` dense arrays of
    order m(n+m) (:data:`CHI_UNESCALATED_ARRAYS` above the congruence stage's largest order,
    ``lmi.proofs.verify.CONGRUENCE_MAX_DIM``) and the largest Kronecker workspace a co-design
    barrier would accept (it refuses one above ``barrier_max_hessian_bytes``, or a Newton
    system above ``barrier_max_newton_dim``)."""
    m, N = problem.m, problem.N
    barrier = 0.0
    if settings.enabled and settings.codesign:
        # the common-T system without the consensus term is set up where the one with it
        # does not fit: its workspace is the same
        barrier = max((barrier_workspace_bytes(m, N, per) for per in (False, True)
                       if newton_fits(m, N, per)), default=0.0)
    k = CHI_DENSE_ARRAYS if m * N <= CONGRUENCE_MAX_DIM else CHI_UNESCALATED_ARRAYS
    what = f"{k} dense arrays of order m(n+m) = {m * N}"
    if barrier:
        what += f" and the co-design's Kronecker workspace of {barrier / 2**30:.2f} GiB"
    return dense_bytes(k, m * N) + barrier, what
