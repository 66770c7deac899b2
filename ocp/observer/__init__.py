"""Distributed observer and distributed control (Section 4, eq. 8-16, 26, 40; Theorems 2-3).

- :mod:`~ocp.observer.design`: the observer of Sections 4-5 and the bound (16);
- :mod:`~ocp.observer.error_dynamics`: W^(chi) (26), its pencil, the closed loops (40)
  and the local rules (9)-(10) they must agree with;
- :mod:`~ocp.observer.threshold`: the exact stability threshold of W^(chi);
- :mod:`~ocp.observer.distributed`: Theorem 3's limit, the simulated distributed loop and
  the chi it runs with.
"""

from .design import (ObserverDesign, ObserverDesignError, coupling_matrix, design_observer,
                     lyapunov_phi, measurement_matrices, paper_chi_bound)
from .distributed import (DistributedContext, DistributedRun, amplitude_range, certified_rerun,
                          choose_chi, distributed_limit, distributed_run, loop_horizon,
                          simulate_distributed)
from .error_dynamics import (consensus_basis, coupling_direction, distributed_loop_matrix,
                             effective_gain, error_matrix, full_closed_loop,
                             leader_consensus_basis, leader_error_dynamics,
                             local_rules_similarity_residual, weighted_error_pencil)
from .threshold import (ThresholdResult, ThresholdStatus, stability_threshold, threshold_survey,
                        with_survey)

__all__ = ["ObserverDesign", "ObserverDesignError", "design_observer", "measurement_matrices",
           "coupling_matrix", "paper_chi_bound", "lyapunov_phi", "error_matrix", "coupling_direction",
           "leader_error_dynamics", "consensus_basis", "leader_consensus_basis",
           "weighted_error_pencil",
           "full_closed_loop", "distributed_loop_matrix", "local_rules_similarity_residual",
           "effective_gain", "ThresholdResult", "ThresholdStatus", "stability_threshold", "threshold_survey", "with_survey",
           "DistributedContext", "DistributedRun",
           "distributed_run", "certified_rerun", "simulate_distributed", "distributed_limit",
           "loop_horizon",
           "choose_chi", "amplitude_range"]
