"""Typed records of a run: one frozen dataclass per section, and the results.json form.

Each analysis section returns one of these; the runner collects them into a
:class:`RunResult`; :func:`run_to_dict` is the one serializer of results.json
and :func:`run_from_dict` reads it back for the ``figures`` command. Fields
marked ``serialize=False`` carry computed objects (P^-, the closed loop, the
observer design, trajectories) to the report and are not written.
"""

from dataclasses import dataclass, field, fields

import numpy as np

from lmi.ladder import ChiLadder
from ocp.optimality import HorizonStudy, Optimality, TranscriptionRow

__all__ = ["SCHEMA_VERSION", "GraphSummary", "RiccatiRecord", "CentralizedRecord", "CoreResult",
           "ObserverRecord", "DistributedRecord", "ObserverResult", "RunResult", "run_to_dict",
           "run_from_dict", "record_to_dict", "SECTIONS", "STUDY_FIELDS", "GROWTH_FIELDS"]

#: Version of the results.json layout. Keys are only ever added.
SCHEMA_VERSION = 3

SECTIONS = ("core", "observer", "finite_horizon", "chi")

#: The dotted result fields of study.csv, after the point, its grid values and its status.
STUDY_FIELDS = ("centralized.p_predicted", "centralized.cost_analytic", "centralized.slowest_rate",
                "riccati.relative_residual", "riccati.norm_P", "observer.chi_paper_bound",
                "observer.exact_threshold", "distributed.p_predicted", "chi.exact_threshold",
                "chi.lmi_fixed_T", "chi.chain_fixed_T", "graph.n", "graph.m",
                "observer.threshold_located_by",
                "observer.threshold_slow_subsystem.rounding_band_relative",
                "observer.threshold_bracket_proof.relative_width",
                "chi.ratio_to_exact_threshold.chain_fixed_T")

#: The fields whose growth with the number of agents n a study fits as a power law, where
#: its points differ in n (:func:`scenarios.studies.growth_exponents`).
GROWTH_FIELDS = ("observer.exact_threshold", "observer.chi_paper_bound", "chi.lmi_fixed_T",
                 "riccati.norm_P")


def _hidden(default=None):
    return field(default=default, repr=False, compare=False, metadata={"serialize": False})


@dataclass(frozen=True)
class GraphSummary:
    """The scenario's graph, leaders and parameters as the run saw them (leaders 1-based)."""

    n: int
    m: int
    edges: int
    leaders: list
    lambda2_leader_graph: float
    alpha: np.ndarray
    a: float
    r: float


@dataclass(frozen=True)
class RiccatiRecord:
    """P^-, the smallest PSD solution of (7), with the checks that earned it."""

    status: str
    reason: str = None
    message: str = None
    method: str = None
    unobservable_dim: int = None
    residual: float = None
    relative_residual: float = None
    unique_psd: bool = None
    uniqueness_detail: str = None
    min_eigenvalue_P: float = None
    norm_P: float = None
    psi1_distance_from_unobservable_subspace: float = None
    seconds: float = None
    notes: list = None
    scipy_care: dict = None
    #: relative condition estimate of P- on the observable part (ocp.care_condition)
    condition_estimate: float = None
    rank_decision: str = None


@dataclass(frozen=True)
class CentralizedRecord:
    """The centralized loop (19): Lemma 3's spectrum, Theorem 1's limit, two simulations.

    The modal solution (``cost_simulated``, ``p_simulated``) is cross-checked by the exact
    endpoint of one block exponential (``*_expm``, ``cross_check``).
    """

    status: str
    reason: str = None
    cost_analytic: float = None
    cost_simulated: float = None
    p_predicted: float = None
    p_simulated: float = None
    pattern_residual_final: float = None
    slowest_rate: float = None
    t_final: float = None
    zero_eigenvalue: list = None
    zero_eigenvalue_relative: float = None
    norm_closed_loop: float = None
    n_nonnegative_eigenvalues: int = None
    psi1_right_residual: float = None
    psi1_hat_left_residual: float = None
    in_U1: bool = None
    p0: float = None
    x_limit_predicted: np.ndarray = None
    z_limit_predicted: np.ndarray = None
    eigenvalues: list = None
    modal_status: str = None
    zero_modes: int = None
    zero_eigenvalue_semisimple: bool = None
    limit_pattern_residual: float = None
    cost_simulated_expm: float = None
    p_simulated_expm: float = None
    cross_check: dict = None
    seconds_cross_check: float = None
    seconds_simulation: float = None


@dataclass(frozen=True)
class CoreResult:
    """Assumptions, P^- and the centralized loop; the objects behind them for later sections."""

    assumptions: dict
    graph: GraphSummary
    riccati: RiccatiRecord
    centralized: CentralizedRecord
    solution: object = _hidden()        # ocp.RiccatiResult, None if no solve
    closed_loop: object = _hidden()     # ocp.closed_loop.ClosedLoopAnalysis
    trajectory: dict = _hidden()        # {"t", "x"}: the centralized loop for the figures


@dataclass(frozen=True)
class ObserverRecord:
    """The distributed observer of Section 4 and the chi it runs with."""

    status: str
    reason: str = None
    lambda2: float = None
    chi_paper_bound: float = None
    chi_paper_printed: float = None
    chi_used: float = None
    chi_choice: str = None
    observable: bool = None
    exact_threshold: float = None
    threshold_intervals: list = None
    threshold_monotone: bool = None
    bound_over_threshold: float = None
    chi_paper_bound_reason: str = None
    checks: dict = None
    paper_printed_chi_abscissa: float = None
    #: half-width, relative to the threshold, of the chi band around it where the spectral
    #: abscissa of W^(chi) is below its rounding level (its sign there is not decided)
    threshold_rounding_band: float = None
    #: how exact_threshold was located: "regula falsi on the slow subsystem" (the crossing of
    #: the slow subsystem of W^(chi), ocp.observer.slow_fast) or "bisection on W^(chi)"
    threshold_located_by: str = None
    #: the crossing bisected on the spectral abscissa of W^(chi) itself
    threshold_bisected: float = None
    #: the slow subsystem's crossing: threshold, abscissa and level there, its own
    #: rounding_band_relative, evaluations; or the reason it was not used
    threshold_slow_subsystem: dict = None
    #: "ok", "undecided" (rounding stopped the scan: the threshold is in threshold_bracket,
    #: whose upper end the bound (16) proves) or "failed"
    threshold_status: str = None
    #: [lo, hi]: W^(lo) proven unstable and W^(hi) proven Hurwitz (lmi.chains.bracket), with
    #: threshold_bracket_proven where every chi >= hi is proven Hurwitz too; else the
    #: undecided scan's [last chi decided unstable, ceiling]
    threshold_bracket: list = None
    threshold_bracket_proven: bool = None
    #: lmi.chains.bracket's record: both ends' proofs, relative width, seconds, reason, and
    #: stable_above_hi (lmi.chains.bracket.stable_above: holds, by, links, seconds, reason)
    threshold_bracket_proof: dict = None


@dataclass(frozen=True)
class DistributedRecord:
    """The distributed loop (9)-(10): Theorem 3's limit against its simulation."""

    status: str
    reason: str = None
    p_predicted: float = None
    p_simulated: float = None
    estimation_error_initial: float = None
    estimation_error_final: float = None
    spectral_abscissa_error: float = None
    in_U2: bool = None
    t_final: float = None
    p_range_over_observer_box: list = None
    observer_box: list = None
    observer_seed: int = None
    simulation_status: str = None
    local_rules_similarity_residual: float = None
    condition_W: float = None
    relative_gap: float = None
    prediction_relative_accuracy: float = None
    paper_printed_p: float = None
    paper_printed_p_reachable_in_box: bool = None


@dataclass(frozen=True)
class ObserverResult:
    """The observer and distributed-loop records, with the design for the chi ladder."""

    observer: ObserverRecord
    distributed: DistributedRecord
    design: object = _hidden()          # ocp.observer.ObserverDesign
    threshold: object = _hidden()       # ocp.observer.ThresholdResult of the paper's T
    run: object = _hidden()             # ocp.observer.DistributedRun with chi_used
    #: the bracket proof while it runs elsewhere (a future); None once its record holds it
    #: (scenarios.sections.settle_observer)
    pending_proof: object = _hidden()
    #: the threshold's readings below its crossing while they run elsewhere (a future)
    pending_survey: object = _hidden()

    @property
    def pending(self):
        return self.pending_proof is not None or self.pending_survey is not None


@dataclass(frozen=True)
class RunResult:
    """Everything one run computed, in section order; ``seconds`` per section."""

    scenario: str
    scenario_file: str
    description: str
    core: CoreResult
    observer: ObserverResult = None
    chi: ChiLadder = None
    finite_horizon: HorizonStudy = None
    seconds: dict = field(default_factory=dict)
    seconds_total: float = None


def record_to_dict(rec):
    """A record's serialized fields, in declaration order."""
    if hasattr(rec, "to_dict"):
        return rec.to_dict()
    return {f.name: getattr(rec, f.name) for f in fields(rec) if f.metadata.get("serialize", True)}


def run_to_dict(run):
    """The results.json mapping of a run (the one serializer).

    Parameters
    ----------
    run : RunResult
        The records of :func:`scenarios.runner.run_scenario`.

    Returns
    -------
    dict
        What results.json holds, JSON-serialisable (docs/scenarios.md).
    """
    c = run.core
    d = {"schema_version": SCHEMA_VERSION, "scenario": run.scenario,
         "scenario_file": run.scenario_file, "description": run.description,
         "assumptions": c.assumptions, "graph": record_to_dict(c.graph),
         "riccati": record_to_dict(c.riccati), "centralized": record_to_dict(c.centralized)}
    if run.observer is not None:
        d["observer"] = record_to_dict(run.observer.observer)
        d["distributed"] = record_to_dict(run.observer.distributed)
    if run.chi is not None:
        d["chi"] = run.chi.to_dict()
    if run.finite_horizon is not None:
        d["finite_horizon"] = [record_to_dict(r) for r in run.finite_horizon.rows]
        d["optimality"] = record_to_dict(run.finite_horizon.optimality)
    d["seconds"] = dict(run.seconds)
    d["seconds_total"] = run.seconds_total
    return d


def _build(cls, d):
    names = {f.name for f in fields(cls) if f.metadata.get("serialize", True)}
    return cls(**{k: v for k, v in (d or {}).items() if k in names})


def run_from_dict(d):
    """A :class:`RunResult` from a results.json mapping (no computed objects, no trajectories)."""
    g = d["graph"]
    graph = _build(GraphSummary, {**g, "alpha": np.asarray(g["alpha"], dtype=float)})
    core = CoreResult(d["assumptions"], graph, _build(RiccatiRecord, d["riccati"]),
                      _build(CentralizedRecord, d["centralized"]))
    obs = None
    if "observer" in d:
        obs = ObserverResult(_build(ObserverRecord, d["observer"]),
                             _build(DistributedRecord, d.get("distributed")))
    chi = ChiLadder.from_dict(d["chi"]) if "chi" in d else None
    fh = None
    if "finite_horizon" in d:
        fh = HorizonStudy(tuple(_build(TranscriptionRow, r) for r in d["finite_horizon"]),
                          _build(Optimality, d.get("optimality")))
    return RunResult(d["scenario"], d.get("scenario_file"), d.get("description", ""), core, obs,
                     chi, fh, d.get("seconds") or {}, d.get("seconds_total"))
