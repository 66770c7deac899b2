"""The smallest positive semi-definite solution of the algebraic Riccati equation.

Lemma 2 (Trentelman et al. 2001): for (A, B) stabilizable and Q PSD, the ARE

    A^T P + P A - P B R^{-1} B^T P + Q = 0                      (eq. 7)

has a smallest PSD solution P^-, and v = -R^{-1} B^T P^- x is optimal for the
free-end-point infinite-horizon LQ problem even when (A, Q) is not
detectable, as in the paper, where (Abar, Qbar) has the unobservable
direction psi_1 by construction.

Modules
-------
- :mod:`~ocp.riccati.routes`: the routes to a stabilizing CARE solution and its residuals;
- :mod:`~ocp.riccati.starts`: where those routes start, and the fallback chain;
- :mod:`~ocp.riccati.minimal`: :func:`minimal_psd_riccati` and :class:`RiccatiResult`;
- :mod:`~ocp.riccati.condition`: the condition of P^- and the comparison with scipy.
"""

from .condition import care_condition, compare_with_scipy_care
from .minimal import RiccatiResult, minimal_psd_riccati
from .routes import (ACCURATE_RTOL, HAVE_EXTENDED, care_residual, care_residual_mf,
                     dual_multifloat_riccati, extended_defect_correction, newton_kleinman,
                     validate_are)

__all__ = ["care_condition", "RiccatiResult", "minimal_psd_riccati", "care_residual",
           "care_residual_mf", "dual_multifloat_riccati", "newton_kleinman",
           "compare_with_scipy_care", "validate_are", "extended_defect_correction",
           "HAVE_EXTENDED", "ACCURATE_RTOL"]
