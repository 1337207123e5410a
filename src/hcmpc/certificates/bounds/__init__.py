"""Explicit partitions and proven bounds (the second layer of :mod:`hcmpc.certificates`).

The affine laws of the auxiliary QPs on a cell (:mod:`~hcmpc.certificates.bounds.laws`), the
cells' geometry (:mod:`~hcmpc.certificates.bounds.geometry`), the explicit partition of ``X1``
(:mod:`~hcmpc.certificates.bounds.partition`; for a scalar state
:mod:`~hcmpc.certificates.bounds.mpqp`), Bernstein bounds of a ratio of quadratics over a
simplex (:mod:`~hcmpc.certificates.bounds.bernstein`) and the global method's work units
(:mod:`~hcmpc.certificates.bounds.units`). Reads only :mod:`~hcmpc.certificates.formulas`.
"""
