"""The numerical settings of patternbench: the methods' tolerances and caps, each defined once.

The rounding rules (the unit roundoff, gamma_n, the rounding levels, the PSD and zero
tolerances) are :mod:`ocp.rounding`'s.

Modules read their values from :data:`DEFAULTS` (a frozen :class:`NumericalSettings`) and
name them locally for readability; a value is changed here, not in the module. Scenario
options (what to run, sizes, work budgets, the user's wall-clock limits) are the scenario's
own tables instead:
``[horizons]`` (:class:`ocp.optimality.HorizonSpec`) and ``[lmi]``
(:class:`lmi.ladder.LadderSettings`).
"""

from dataclasses import dataclass

__all__ = ["NumericalSettings", "DEFAULTS"]


@dataclass(frozen=True)
class NumericalSettings:
    """Tolerances and caps of the numerical methods, grouped by method."""

    # rank and kernel decisions, relative to the norms involved (ocp.linalg)
    rank_rtol: float = 1e-9
    # P^- (ocp.riccati): accurate below this relative residual
    riccati_accurate_rtol: float = 1e-10
    # the dual multi-float route is tried first when scipy's Schur residual exceeds this
    riccati_dual_first_rtol: float = 1e-8
    # dual Newton: converged within this many units of the multi-float roundoff ...
    dual_newton_converged_ulps: int = 32
    # ... and a start is kept if Newton from it gets within this many
    dual_newton_kept_ulps: float = 1e4
    # Rump preconditioner passes of the refined multi-float solve (ocp.multifloat)
    multifloat_preconditioner_passes: int = 4
    # closed loop (ocp.closed_loop): zero modes lie within this fraction of ||A~||
    zero_mode_rtol: float = 1e-9
    # largest cond(W^T V) of a semisimple zero eigenvalue
    semisimple_cond: float = 1e8
    # simulation (ocp.simulation): modal propagation refused above this cond(V)
    modal_cond_limit: float = 1e8
    # Radau's cap: evaluations per state, and at least this many (the count moves with the
    # rounding of the step control's LU factors, so the cap leaves a wide margin)
    radau_evaluations_per_state: int = 100000
    radau_min_evaluations: int = 500000
    # longest horizon of a re-run with a certified chi (ocp.observer; modal, exact at any t)
    rerun_horizon_cap: float = 1e9
    # most Hamiltonian steps of a Riccati-ODE reference (ocp.riccati_ode)
    max_hamiltonian_steps: int = 20000
    # transcriptions (ocp.transcription): checks of every returned point
    dynamics_tol: float = 1e-8
    stationarity_tol: float = 1e-6
    riccati_refinement_steps: int = 3
    # the finite-horizon study (ocp.optimality)
    shooting_target: float = 1e-6
    refine_max_intervals: int = 8000
    refine_max_kkt_blocks: float = 4.0e7
    graded_step_tolerance: float = 0.05
    cross_check_max_intervals: int = 50
    # LMIs (lmi.ladder.chi): strictness margin, certificate inflations, co-design gap
    lmi_margin: float = 1e-7
    inflation_ladder: tuple = (1e-6, 1e-5, 1e-4, 1e-3)
    codesign_tol: float = 1e-7
    # the barrier method (lmi.interior.codesign_barrier): workspace and Newton-system limits. A dense
    # Newton system of d variables costs d^3 / 3 for its Cholesky factor after m^2 Kronecker
    # pairs to assemble it: above 4000 one system takes seconds, and a path needs tens to
    # hundreds of them, more than a co-design's work budget buys
    barrier_max_hessian_bytes: float = 2e9
    barrier_max_newton_dim: int = 4000
    # ... and the fewest Newton steps, at their estimated flops, that a work budget must
    # afford for the barrier to begin: the start lies far off the central path, whose first
    # centring takes several steps and raises chi before the later ones lower it, so a
    # budget for fewer returns the certified start at once
    barrier_min_affordable_steps: int = 10
    # memory (ocp.resources): upper estimates of each section's peak, checked against the
    # peaks that benchmarks/section_memory.py measures, and the share of the machine a run
    # may plan for. The observer and chi sections hold dense arrays of order m(n+m) (chi
    # also the co-design barrier's Kronecker workspace); the finite-horizon section N x N
    # matrices on each interval of its finest mesh. Both sections' proofs (lmi.proofs.verify)
    # peak in the congruence stage: a three-term product holds its operands' parts, up to
    # nine slices of each and its accumulators, beside the matrix's parts and bounds, about
    # fifty arrays
    observer_dense_arrays: int = 64
    chi_dense_arrays: int = 64
    # ... and where those proofs are not escalated to the congruence stage (above its
    # largest order, and the observer's bracket proof not attempted): the dense
    # eigenvalue problems, Lyapunov solves and double-double stages
    observer_unproven_arrays: int = 24
    chi_unescalated_arrays: int = 40
    horizon_arrays_per_interval: int = 6
    # ... plus what any section adds before its arrays (modules loaded on first use, the
    # allocator's arenas)
    section_floor_bytes: float = 2.0 ** 28
    memory_fraction: float = 0.8
    # the paper's claims (ocp.observer.distributed, scenarios.report.claims): Theorems 1
    # and 3 hold when the simulated limit is within this of the predicted one ...
    theorem_relative_gap: float = 1e-6
    # ... and Theorem 2 when the estimation errors fall below this fraction of their start
    error_decay: float = 1e-8
    # Lyapunov chains (lmi.chains.chain, lmi.ladder): link shrink factor, start above the threshold
    chain_shrink: float = 0.9
    chain_margin: float = 1e-2


#: The settings every module uses.
DEFAULTS = NumericalSettings()
