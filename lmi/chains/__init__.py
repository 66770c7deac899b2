"""Lyapunov chains and the proven bracket of the exact threshold.

- :mod:`~lmi.chains.chain`: modal chains, each link one Lyapunov matrix proving W^(chi)
  Hurwitz on an interval of chi;
- :mod:`~lmi.chains.split_chain`: chains built in the slow-fast split's coordinates, where
  the modal links do not verify;
- :mod:`~lmi.chains.bracket`: the exact threshold as a bracket whose ends are proven.

It imports :mod:`ocp`, :mod:`lmi.interior`, :mod:`lmi.proofs` and :mod:`lmi.closed_form`.
"""
