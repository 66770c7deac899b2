"""Proofs about the floating-point numbers at hand.

- :mod:`~lmi.proofs.definite`: the definiteness verdict and its stages, escalating from
  double to double-double, a congruence, and ball arithmetic (python-flint);
- :mod:`~lmi.proofs.by_blocks`: definiteness from a matrix's blocks, the slow one's Schur
  complement decided at its own order, and the bounded three-term products that form them;
- :mod:`~lmi.proofs.verify`: Lyapunov and inertia verdicts, their matrices formed with a
  bound or error-free, decided by those stages;
- :mod:`~lmi.proofs.split_verdict`: the same verdicts in the slow-fast split's coordinates;
- :mod:`~lmi.proofs.certificate`: every LMI point certified independently of its solver.

It imports :mod:`ocp`, :mod:`lmi.interior`, :mod:`lmi.rung` and :mod:`lmi.closed_form`.
"""
