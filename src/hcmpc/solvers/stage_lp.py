"""The stage-wise feasibility LPs, now in :mod:`hcmpc.transcription.stage_lp` (path kept)."""

from hcmpc.transcription.stage_lp import StageLP

__all__ = ["StageLP"]
