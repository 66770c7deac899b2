"""lmi: the coupling-gain condition of Section 4 as LMIs, solved by structure and certified.

- :mod:`~lmi.chi`: the one-variable LMIs (Schur condition (15), fixed-T condition (14));
- :mod:`~lmi.codesign`: the co-designs of T (common) or T_j (per leader) with chi;
- :mod:`~lmi.closed_form`: their closed forms and the consensus reduction;
- :mod:`~lmi.certificate`: the solver-independent certificates of every point;
- :mod:`~lmi.solvers`: the solver vocabulary and which one each structure calls for;
- :mod:`~lmi.scalar_barrier`, :mod:`~lmi.codesign_barrier`, :mod:`~lmi.newton`,
  :mod:`~lmi.svec`: the project's interior-point methods (one variable; the co-designs'
  Newton systems from Kronecker blocks; the one damped-Newton driver; the svec algebra);
- :mod:`~lmi.verify`: verdicts that are proofs about the floats given (Lyapunov, inertia,
  definiteness), escalating from double to multi-float and mpmath;
- :mod:`~lmi.bracket`: the exact threshold as a bracket whose ends are proven;
- :mod:`~lmi.chain`: Lyapunov chains certifying W^(chi) on intervals of chi;
- :mod:`~lmi.ladder`: every rung in order, from bound (16) to the exact threshold.

By default no cvxpy solver runs: the one-variable LMIs and the co-designs are solved by the
project's barrier methods; CVXOPT, Clarabel and SCS are selectable (``[lmi]`` in a scenario).
"""
