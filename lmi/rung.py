"""One rung of the chi ladder as one frozen record: :class:`RungResult` and its status.

Every rung, whatever computed it (a closed form, an LMI solver, a co-design, a Lyapunov
chain), ends as a :class:`RungResult`. Its :class:`RungStatus` says how the method ended;
``restriction`` and ``limit`` say what kind of point it is. Behaviour reads these fields;
``reason`` and ``solver_status`` are for people only.
"""

import enum
from dataclasses import dataclass, field, replace

__all__ = ["RungStatus", "RungResult", "CHAIN_POINT"]

#: The certificate point of a Lyapunov chain.
CHAIN_POINT = "chain: every chi above it"


class RungStatus(enum.Enum):
    """How a rung's method ended."""

    #: it ran to its end: an optimum, an exact number, or a chain that stopped at its floor
    OPTIMUM = "optimum"
    #: it stopped at its iteration cap at a strictly feasible point (``limit`` says which)
    FEASIBLE = "feasible"
    #: the optimum of a restriction of the rung's LMI (``restriction`` names the family)
    RESTRICTED = "restricted"
    #: a work budget or the user's wall-clock limit stopped it at a feasible point
    BUDGET = "budget"
    #: it stalled at a feasible point: an upper bound, not a proven optimum
    STALLED = "stalled"
    #: the solve failed or found nothing (``reason`` says why)
    FAILED = "failed"
    #: it was not run (disabled, too large, or not needed; ``reason`` says which)
    NOT_RUN = "not run"


#: The statuses whose point is feasible but not the rung's optimum.
_STOPPED = (RungStatus.FEASIBLE, RungStatus.BUDGET)


@dataclass(frozen=True)
class RungResult:
    """One rung: its chi, effective gain, certificate state, status and the reason for it.

    Attributes
    ----------
    key : str
        The rung's name (:data:`lmi.ladder.RUNG_KEYS`).
    chi : float or None
        The certified (inflated) chi, or the solver's value if it is not certified.
    effective_gain : float or None
        chi * max_j lambda_max(T_j^{-1}).
    certified : bool or None
        None for closed forms (exact numbers, nothing to certify).
    seconds : float or None
    reason : str
        Why it is (not) certified; for people, never read by the code.
    ratio_to_exact_threshold : float or None
    solver : str or None
        What produced ``chi`` (:mod:`lmi.interior.solvers`, "closed form", "Lyapunov chain", ...).
    status : RungStatus or None
        How the method ended (None for a rung read back from results.json).
    restriction : str or None
        The family the point is restricted to (``T = I``, ``T_j = s_j T``, ...).
    limit : str or None
        What stopped a FEASIBLE or BUDGET point ("work budget", "time limit",
        "Newton-step cap").
    T_list : list of ndarray or None
        The Lyapunov matrices the observer uses with this chi (None: the paper's T).
    Y : ndarray or None
        A common-T co-design's consensus term.
    proof : tuple or None
        (Verdict, the Lyapunov matrix's name, what was checked independently) of a rung that
        proves itself with a Lyapunov matrix other than blkdiag(T_j).
    proof_of : str or None
        The rung whose point, certificate and re-run this one's are.
    wall_clock : bool
        Whether the user's opt-in wall-clock limit stopped a solve behind this point.
    own_threshold : lmi.ladder.context.OwnThreshold or None
        A certified co-design's own exact threshold, where its chain starts (not stored
        here: ``chi.codesign_thresholds`` holds it).
    dual_bound : lmi.proofs.dual_bound.DualBound or None
        A co-design's proven lower bound on its own optimum (``chi.codesign_bound`` holds
        it; None for the other rungs).
    checks : dict
        The certificate's and the solver's details (not stored).
    solver_status : str or None
        The solver's own words for how it ended (not stored; for benchmarks and people).
    """

    key: str
    chi: float = None
    effective_gain: float = None
    certified: bool = None
    seconds: float = None
    reason: str = None
    ratio_to_exact_threshold: float = None
    solver: str = None
    status: RungStatus = field(default=None, compare=False)
    restriction: str = field(default=None, compare=False)
    limit: str = field(default=None, compare=False)
    T_list: list = field(default=None, repr=False, compare=False)
    Y: object = field(default=None, repr=False, compare=False)
    proof: object = field(default=None, repr=False, compare=False)
    proof_of: str = field(default=None, repr=False, compare=False)
    wall_clock: bool = field(default=False, repr=False, compare=False)
    own_threshold: object = field(default=None, repr=False, compare=False)
    dual_bound: object = field(default=None, repr=False, compare=False)
    checks: dict = field(default_factory=dict, repr=False, compare=False)
    solver_status: str = field(default=None, repr=False, compare=False)

    @property
    def point(self):
        """What a certified rung's chi is, as ``chi.certificate.*.point`` records it: the
        optimum, a feasible point (and what stopped it or restricts it), or a chain's."""
        if self.key.startswith("chain"):
            return CHAIN_POINT
        if self.restriction is not None:
            return "feasible: restricted to " + self.restriction
        if self.status in _STOPPED:
            return "feasible: " + self.limit
        if self.status is RungStatus.STALLED:
            return "feasible: stalled"
        return "optimum"

    def but(self, **changes):
        """This result with ``changes`` (:func:`dataclasses.replace`)."""
        return replace(self, **changes)

    @classmethod
    def failure(cls, key, exc, **fields):
        """A FAILED rung for an exception its solve raised: a reported failure, never a
        traceback."""
        return cls(key, certified=False, status=RungStatus.FAILED,
                   reason=f"numerical failure: {type(exc).__name__}: {exc}"[:400], **fields)

    @classmethod
    def not_run(cls, key, reason, **fields):
        """A NOT_RUN rung, with the reason."""
        return cls(key, certified=False, status=RungStatus.NOT_RUN, reason=reason, **fields)
