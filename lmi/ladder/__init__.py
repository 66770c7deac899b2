"""The chi ladder: bound (16), the LMI rungs, the co-designs, the exact threshold and the chains.

Each rung is a sufficient condition on the coupling gain chi of the distributed observer
(10); each removes one relaxation of the one before, so their effective gains
chi * lambda_max(T^-1) fall towards the exact stability threshold of W^(chi). Every LMI
result is certified a posteriori (:func:`lmi.proofs.certificate.certify`), and every certified
chi is re-run through the distributed loop by a caller-supplied ``rerun`` (see
:func:`ocp.observer.certified_rerun`).

Modules
-------
- :mod:`~lmi.ladder.chi`: the one-variable LMIs (Schur condition (15), fixed-T condition (14));
- :mod:`~lmi.ladder.codesign`: the co-designs of T (common) or T_j (per leader) with chi;
- :mod:`~lmi.ladder.consensus_lyapunov`: one Lyapunov matrix I (x) Z + 1 1^T (x) Y for every
  chi above one value;
- :mod:`~lmi.ladder.settings`: the ``[lmi]`` settings and the memory estimate;
- :mod:`~lmi.ladder.context`: :class:`LadderContext`, what every rung is a function of;
- :mod:`~lmi.ladder.rungs`: the rungs below the chains, and their :data:`REGISTRY`;
- :mod:`~lmi.ladder.chain_rungs`: each design's Lyapunov chain;
- :mod:`~lmi.ladder.record`: :class:`ChiLadder`, the ladder's record;
- :mod:`~lmi.ladder.run`: :func:`chi_ladder`, which orders them.

It imports the rest of :mod:`lmi` and :mod:`ocp`; nothing else in :mod:`lmi` imports it. It
knows nothing of where its tasks run: an executor is passed in.
"""

from .context import LadderContext, OwnThreshold, paper_T_multiple
from .record import RUNG_KEYS, ChiLadder
from .rungs import REGISTRY
from .run import chi_ladder
from .settings import CHAIN_MARGIN, LadderSettings, ladder_memory_bytes

__all__ = ["RUNG_KEYS", "LadderSettings", "ChiLadder", "chi_ladder", "ladder_memory_bytes",
           "CHAIN_MARGIN", "paper_T_multiple", "LadderContext", "OwnThreshold", "REGISTRY"]
