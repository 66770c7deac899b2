"""ocp: the pattern-formation optimal-control problem of Li, Li, Liu & Hu.

Model (Sections 2-3), smallest PSD Riccati solution (Lemma 2), centralized
closed loop (Lemma 3, Theorem 1), simulation, finite-horizon transcriptions
and the distributed observer (Section 4).
"""

from .errors import (GraphError, InputError, InvalidMatrixError, NotObservableError,
                     NotStabilizableError, NumericalFailure, PatternbenchError, PatternError)
from .graphs import (Graph, algebraic_connectivity, cycle_graph, edge_graph,
                     grid_graph, leader_graph, path_graph)
from .model import PatternProblem
from .pattern import checkerboard, pattern_amplitude, pattern_weight, stripes
from .riccati import (RiccatiResult, care_condition, care_residual, compare_with_scipy_care,
                      minimal_psd_riccati, newton_kleinman)

__all__ = [
    "Graph", "GraphError", "InputError", "InvalidMatrixError", "NotObservableError",
    "NotStabilizableError",
    "NumericalFailure", "PatternError", "PatternProblem", "PatternbenchError",
    "RiccatiResult", "algebraic_connectivity", "care_condition", "care_residual", "checkerboard",
    "compare_with_scipy_care", "cycle_graph", "edge_graph", "grid_graph",
    "leader_graph", "minimal_psd_riccati", "newton_kleinman", "path_graph",
    "pattern_amplitude", "pattern_weight", "stripes",
]
