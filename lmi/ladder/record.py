"""The ladder's record: every rung in ladder order, its certificates, chains and re-runs.

:class:`ChiLadder` is what :func:`lmi.ladder.chi_ladder` returns and what results.json's
``chi`` holds (:meth:`ChiLadder.to_dict`, :meth:`ChiLadder.from_dict`).
"""

from dataclasses import dataclass, field

from .consensus_lyapunov import KEY as CONSENSUS_KEY
from ..proofs.formation import ABOUT
from ..rung import RungResult, RungStatus

__all__ = ["RUNG_KEYS", "NOT_COMPUTED", "ChiLadder", "certificates"]

#: The rungs in ladder order (each <= the previous in effective gain), then the Lyapunov
#: chains, each certifying one design from (1 + CHAIN_MARGIN) x that design's threshold.
RUNG_KEYS = ("paper_bound", "lmi_schur", "lmi_fixed_T", "closed_form_fixed_T", CONSENSUS_KEY,
             "codesign_common", "codesign_per_leader", "exact_threshold", "chain_fixed_T",
             "chain_codesign_common", "chain_codesign_per_leader")

#: The statuses of a ladder whose rungs were not computed.
NOT_COMPUTED = ("not_applicable", "refused")

_COLUMNS = ("effective_gain", "certified", "seconds", "reason", "solver")


def certificates(rungs, proofs):
    """``chi.certificate``: for each certified rung, what its point is and the proof that
    W^(chi) is Hurwitz there (its own, or :func:`lmi.proofs.certificate.rung_proof`'s in
    ``proofs``)."""
    out = {}
    for r in rungs:
        if not r.certified or r.chi is None or r.proof_of is not None:
            continue
        if r.proof is not None:
            v, matrix, independent = r.proof
        else:
            v, matrix = proofs[r.key]
            independent = ("X > 0 and W^T X + X W < 0 decided by lmi.proofs.verify on W(chi) formed "
                           "from the returned chi and T_j alone, not from the LMI's assembly "
                           "or its solver")
        out[r.key] = {"point": r.point, **v.as_dict(),
                      "lyapunov_matrix": matrix, "independent": independent, "about": ABOUT}
    for r in rungs:
        if r.certified and r.proof_of in out:
            shared = out[r.proof_of]
            out[r.key] = {**shared, "point": r.point,
                          "independent": f"{shared['independent']} ({r.proof_of}'s "
                                         "certificate: the same chi and T_j)"}
    return {r.key: out[r.key] for r in rungs if r.key in out}


@dataclass(frozen=True)
class ChiLadder:
    """Every rung in :data:`RUNG_KEYS` order, the co-designs' own thresholds, the chains and
    the re-runs of the distributed loop with each certified chi."""

    lambda2: float
    rungs: tuple = ()
    codesign_thresholds: dict = field(default_factory=dict)
    chain: dict = field(default_factory=dict)
    codesign_solver: str = None
    rerun: dict = field(default_factory=dict)
    status: str = "ok"
    reason: str = None
    #: per certified rung: point, holds, precision, margin, level, seconds, detail,
    #: lyapunov_matrix, independent (:func:`_certificates`)
    certificate: dict = field(default_factory=dict)
    #: the rungs that the user's opt-in wall-clock limits stopped (empty by default)
    wall_clock_stopped: tuple = ()
    #: per co-design rung: its proven dual bound and gap (:mod:`lmi.proofs.dual_bound`)
    codesign_bound: dict = field(default_factory=dict)

    def rung(self, key):
        """The rung named ``key`` (one of :data:`RUNG_KEYS`)."""
        for r in self.rungs:
            if r.key == key:
                return r
        raise KeyError(key)

    @classmethod
    def not_applicable(cls, reason, lambda2, status="not_applicable"):
        """No rung computed: ``status`` "not_applicable" (an assumption fails) or "refused"
        (the ladder would not fit in memory), with the reason."""
        return cls(lambda2, tuple(RungResult(k, status=RungStatus.NOT_RUN) for k in RUNG_KEYS),
                   status=status,
                   reason=reason)

    @property
    def computed(self):
        """Whether the rungs were computed (not not-applicable, not refused)."""
        return self.status not in NOT_COMPUTED

    def to_dict(self):
        """The results.json form: one column dict per attribute, keyed by rung."""
        if not self.computed:
            d = {k: None for k in RUNG_KEYS}
            d.update(status=self.status, reason=self.reason, lambda2=self.lambda2)
            for col in ("effective_gain", "certified", "seconds"):
                d[col] = {k: None for k in RUNG_KEYS}
            return d
        d = {"lambda2": self.lambda2}
        d.update({r.key: r.chi for r in self.rungs})
        for col in _COLUMNS:
            d[col] = {r.key: getattr(r, col) for r in self.rungs}
        d["codesign_thresholds"] = self.codesign_thresholds
        d["chain"] = self.chain
        d["codesign_solver"] = self.codesign_solver
        d["rerun"] = self.rerun
        d["ratio_to_exact_threshold"] = {r.key: r.ratio_to_exact_threshold for r in self.rungs}
        d["certificate"] = self.certificate
        d["wall_clock_stopped"] = list(self.wall_clock_stopped)
        d["codesign_bound"] = self.codesign_bound
        return d

    @classmethod
    def from_dict(cls, d):
        """Inverse of :meth:`to_dict` (the Lyapunov matrices are not stored)."""
        if d.get("status") in NOT_COMPUTED:
            return cls.not_applicable(d.get("reason"), d.get("lambda2"), d["status"])
        cols = {c: d.get(c) or {} for c in _COLUMNS + ("ratio_to_exact_threshold",)}
        rungs = tuple(RungResult(k, d.get(k), **{c: cols[c].get(k) for c in cols})
                      for k in RUNG_KEYS)
        return cls(d.get("lambda2"), rungs, d.get("codesign_thresholds") or {},
                   d.get("chain") or {}, d.get("codesign_solver"), d.get("rerun") or {},
                   certificate=d.get("certificate") or {},
                   wall_clock_stopped=tuple(d.get("wall_clock_stopped") or ()),
                   codesign_bound=d.get("codesign_bound") or {})
