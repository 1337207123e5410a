"""Evidence: the extremes of the ratios (the third layer of :mod:`hcmpc.certificates`).

The :class:`~hcmpc.certificates.evidence.evidence.Evidence` type and every strategy that
produces one: pointwise (:mod:`~hcmpc.certificates.evidence.decomposition`,
:func:`~hcmpc.certificates.evidence.evidence.over_points`), exact for one-dimensional LQ
problems (:mod:`~hcmpc.certificates.evidence.exact1d`), global for LQ problems in any
dimension (:mod:`~hcmpc.certificates.evidence.global_`), sampled
(:mod:`~hcmpc.certificates.evidence.estimate`), a posteriori along a trajectory
(:mod:`~hcmpc.certificates.evidence.aposteriori`) and Proposition 4's delta
(:mod:`~hcmpc.certificates.evidence.holdability`). Reads the formulas and the bounds.
"""
