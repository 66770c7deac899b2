"""Finite-horizon CasADi transcriptions of problem (4) on [0, T_f] (free end state).

The problem is kept apart from its transcription (rockit style)::

    fh = FiniteHorizonOCP(problem, xbar0, Tf)
    res = fh.solve(MultipleShooting(intervals=400), solver="hpipm")

Each method tag owns its transcription: :mod:`~ocp.transcription.shooting` (exact
zero-order hold, Van Loan) and :mod:`~ocp.transcription.collocation`. Both are
linear-quadratic, so each is assembled numerically as a sparse QP in the stage order HPIPM
expects (:mod:`~ocp.transcription.qp`). ``solver`` is a CasADi QP plugin (``hpipm``,
``qpoases``, ``osqp``, ``proxqp``, ``daqp``), an NLP plugin (``ipopt``, ``fatrop``),
``kkt-qr`` (CasADi's sparse QR on the KKT system; :mod:`~ocp.transcription.casadi_backend`)
or ``riccati`` (the KKT system factorised by the backward Riccati recursion in numpy;
:mod:`~ocp.transcription.riccati_kkt`). Every returned point is checked against the
transcribed dynamics and stationarity (:mod:`~ocp.transcription.problem`).
"""

from .casadi_backend import KKT_SOLVERS, NLP_SOLVERS, QP_SOLVERS, clear_conic_cache
from .collocation import Collocation
from .problem import ALL_SOLVERS, FiniteHorizonOCP, FiniteHorizonResult, available_solvers
from .riccati_kkt import RECURSION_SOLVERS
from .shooting import MultipleShooting, equidistributed_grid

__all__ = ["FiniteHorizonOCP", "MultipleShooting", "Collocation", "FiniteHorizonResult",
           "equidistributed_grid", "QP_SOLVERS", "NLP_SOLVERS", "KKT_SOLVERS",
           "RECURSION_SOLVERS", "ALL_SOLVERS", "available_solvers", "clear_conic_cache"]
