"""lmi: the coupling-gain condition of Section 4 as LMIs, solved by structure and certified.

Four subpackages and two shared modules, each importing only those listed before it:

- :mod:`~lmi.rung` and :mod:`~lmi.closed_form`: one rung's record (:class:`~lmi.rung.RungResult`
  and its status), and the closed forms of (14) and (15) with the consensus reduction;
- :mod:`~lmi.interior`: the project's interior-point methods (one variable; the co-designs'
  Newton systems from Kronecker blocks; the one damped-Newton driver; the svec algebra) and
  the solver vocabulary;
- :mod:`~lmi.proofs`: verdicts that are proofs about the floats given (Lyapunov, inertia,
  definiteness), escalating from double to multi-float and ball arithmetic, and the
  solver-independent certificate of every LMI point;
- :mod:`~lmi.chains`: Lyapunov chains certifying W^(chi) on intervals of chi, and the exact
  threshold as a bracket whose ends are proven;
- :mod:`~lmi.ladder`: the rungs (the one-variable LMIs, the co-designs, the consensus
  Lyapunov matrix) and the ladder that orders them, from bound (16) to the exact threshold.

Nothing here knows where a task runs: the ladder takes an executor. By default no cvxpy
solver runs: the one-variable LMIs and the co-designs are solved by the project's barrier
methods; CVXOPT, Clarabel and SCS are selectable (``[lmi]`` in a scenario).
"""
