"""TOML configurations -> validated problems and settings.

A configuration describes one HC-MPC problem (eq:VN_Ntilde) or one problem
with a K-segment constraint schedule, plus simulation, solver and certificate
settings. The smallest complete example (the scalar a priori example)::

    [model]
    kind = "linear"
    A = [[1.5]]
    B = [[1.0]]
    [cost]
    Q = [[1.0]]
    R = [[16.0]]
    [inputs]
    lower = [-5.0]
    upper = [5.0]
    [sets.X1]
    lower = [-5.0]
    upper = [5.0]
    [sets.X2]
    lower = [-15.0]
    upper = [15.0]
    [horizon]
    N = 5
    Ntilde = 3
    [simulation]
    x0 = [5.0]
    steps = 200

The schema (every table, key, type, default and meaning) is declared once, as
data, in :mod:`hcmpc.config.schema`; the loader checks keys against it and the
documentation's configuration reference is rendered from it
(:func:`hcmpc.config.reference.render_markdown`). Every table rejects unknown
keys with a did-you-mean suggestion. The ``[certify]`` table is
:class:`~hcmpc.settings.certify.CertifyOptions` (the same names as the
Python keywords and the ``hcmpc certify`` flags). Errors name the TOML field
(``cost.Q``); the library itself names Python arguments (``Q``), and the CLI
the flag the user typed (``--x0``).
"""

from hcmpc.config._loader import (
    TOP_LEVEL_KEYS,
    Config,
    apply_overrides,
    builtin_configs,
    check_backend,
    load_config,
    parse_config,
    read_toml,
    resolve_config_path,
)
from hcmpc.settings.run import SimulationSettings, SolverSettings

__all__ = [
    "TOP_LEVEL_KEYS",
    "Config",
    "SimulationSettings",
    "SolverSettings",
    "apply_overrides",
    "builtin_configs",
    "check_backend",
    "load_config",
    "parse_config",
    "read_toml",
    "resolve_config_path",
]
