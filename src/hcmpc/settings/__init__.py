"""Every settings class of hcmpc, declared once with :func:`hcmpc.fields.setting`.

One class per concern (the closed loop, the solver, the horizons, the
certificates, the plant's disturbance and measurement noise, where work
runs, a sweep's grid, the invariant-set recursion,
the C export). Validation, the TOML keys, the CLI flags with their help and
defaults, and the configuration reference are all computed from these
declarations (:mod:`hcmpc.fields`); nothing else writes a setting's default.
"""

from hcmpc.settings.certify import CertifyOptions
from hcmpc.settings.execution import ExecutionOptions
from hcmpc.settings.plant import DisturbanceSettings, MeasurementSettings
from hcmpc.settings.run import HorizonSettings, SimulationSettings, SolverSettings
from hcmpc.settings.target import InputRateSettings, TargetSettings
from hcmpc.sets.soft import SOFT_FLAGS

#: the settings of a run that a configuration's tables hold (and their flags override)
RUN = (HorizonSettings, SimulationSettings, SolverSettings, CertifyOptions, DisturbanceSettings,
       MeasurementSettings)
#: the settings that describe the problem itself (a setpoint, an input rate): TOML keys and
#: flags like the others, but part of the problem (its hash, :mod:`hcmpc.tracking`)
PROBLEM = (TargetSettings, InputRateSettings)
#: every settings class of a run, in the order the reference and ``hcmpc config`` list them
ALL = (*RUN, *PROBLEM, ExecutionOptions, *SOFT_FLAGS)

__all__ = ["ALL", "PROBLEM", "RUN", "CertifyOptions", "DisturbanceSettings",
           "ExecutionOptions", "HorizonSettings", "InputRateSettings", "MeasurementSettings",
           "SimulationSettings", "SolverSettings", "TargetSettings"]
