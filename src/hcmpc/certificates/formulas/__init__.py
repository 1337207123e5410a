"""The paper's formulas: the lowest layer of :mod:`hcmpc.certificates`.

Pure mathematics of the paper, each piece citing the ``\\label`` it implements:
the pointwise ratios and the nodes they read (:mod:`~hcmpc.certificates.formulas.ratios`),
the closed-form certificates and bounds (:mod:`~hcmpc.certificates.formulas.closed_form`),
the decay rates chosen from the extremes (:mod:`~hcmpc.certificates.formulas.decay`),
the bounds that hold by construction (:mod:`~hcmpc.certificates.formulas.structural`) and
when a result applies (:mod:`~hcmpc.certificates.formulas.conditions`).

Layers, lowest first: ``formulas``, ``bounds``, ``evidence``, ``report``; each imports only
from its own and lower layers (``tests/certificates/test_layers.py``).
"""
