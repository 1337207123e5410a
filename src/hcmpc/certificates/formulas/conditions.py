"""When a result of the paper applies: :class:`NotApplicable` and the horizon condition.

A result that does not apply raises :class:`NotApplicable` with the reason; the
report turns it into a ``not applicable`` certificate. Raised at every layer
that decides applicability: here (the horizons), by the evidence (a failed
solve, Proposition 4 without a bridge) and by the report.
"""

from __future__ import annotations


class NotApplicable(Exception):
    """A paper result does not apply here; the message is the reason."""


def lemma_horizons(N: int, Nt: int) -> None:
    """Lemmas 4 and 7 (and everything built on them) need ``N >= 3``, ``2 <= Ntilde <= N-1``."""
    if not (N >= 3 and 2 <= Nt <= N - 1):
        raise NotApplicable(f"needs N >= 3 and 2 <= Ntilde <= N-1 (Lemmas 4 and 7); got (N, "
                            f"Ntilde) = ({N}, {Nt}): for Ntilde = N the bound is an equality, use "
                            "alpha_rdp")
