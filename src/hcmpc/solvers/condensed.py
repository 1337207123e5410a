"""The condensed QP, now in :mod:`hcmpc.transcription.condensed` (this import path is kept)."""

from hcmpc.transcription.condensed import (
    PRESTABILISE_ABOVE,
    CondensedQP,
    RowInfo,
    condense,
    first_infeasible_stage,
    lqr_gain,
    plain_condition_bound,
)

__all__ = ["PRESTABILISE_ABOVE", "CondensedQP", "RowInfo", "condense", "first_infeasible_stage",
           "lqr_gain", "plain_condition_bound"]
