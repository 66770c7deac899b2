"""The interior-point methods of :mod:`lmi`, and the solver vocabulary.

- :mod:`~lmi.interior.newton`: the one damped-Newton driver, its path-following loop and the
  work budget every path shares;
- :mod:`~lmi.interior.scalar_barrier`: the barrier method for LMIs in one variable;
- :mod:`~lmi.interior.codesign_barrier`: the co-designs' barrier, with Newton systems
  assembled from Kronecker blocks;
- :mod:`~lmi.interior.primal_dual`: the co-designs' primal-dual method;
- :mod:`~lmi.interior.svec`: the svec algebra of symmetric matrices;
- :mod:`~lmi.interior.solvers`: the solver names, and which one each structure calls for.

It imports :mod:`ocp` only, nothing else of :mod:`lmi`.
"""
