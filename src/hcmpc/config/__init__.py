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

Schema (every table rejects unknown keys with a did-you-mean suggestion):

``description``
    Free text.
``[model]``
    ``kind`` is one of

    - ``"linear"``: ``A`` (nx x nx), ``B`` (nx x nu);
    - ``"nonlinear"``: ``f = "package.module:function"`` with ``x+ = f(x, u)``
      on CasADi symbols, ``nx``, ``nu``;
    - ``"continuous"``: ``f`` with ``dx/dt = f(x, u)``, ``nx``, ``nu``, ``dt``,
      ``substeps`` (RK4 steps per sample, default 1);
    - ``"scalar"``, ``"double-integrator"``, ``"quadrotor"``: the paper's
      examples (:mod:`hcmpc.examples`), which supply dynamics, cost, inputs,
      ``X1``, ``X2``, horizons and ``x0``; any of those tables in the file
      overrides the built-in one. ``variant = "speed-limit"`` (double integrator)
      and ``variant = "fully-constrained"`` (quadrotor) pick the variants;
    - ``"package.module:function"``: a user function called with the keys of
      ``[model.params]`` as keyword arguments, returning an
      :class:`~hcmpc.problem.HCMPCProblem` (used like a built-in) or a
      :class:`~hcmpc.models.Dynamics` (cost, inputs and sets then come from the file).
``[cost]``
    ``Q``, ``R``: positive definite matrices (a flat array is a diagonal), or
    ``l = "package.module:function"`` for a general stage cost ``l(x, u)``.
``[inputs]``
    ``lower``, ``upper`` (a box) or ``H``, ``h`` (a polytope ``H u <= h``); U
    must be compact and contain 0.
``[sets.NAME]``
    ``kind`` (inferred from the keys when omitted) is one of ``"box"``
    (``lower``, ``upper``; ``inf``/``-inf`` for a missing bound), ``"polytope"``
    (``H``, ``h``), ``"intersection"`` (``parts``: an array of set names or of
    set tables, e.g. ``[[sets.X1.parts]]``), ``"cbf"`` (``gamma`` in (0, 1],
    affine barrier ``h(x) = a x + b`` with ``a``, ``b``, or ``h = "module:function"``),
    ``"keep-out"`` (``center``, ``radius``, ``margin``, optional ``C`` selecting
    the coordinates, default the first ``len(center)``), ``"norm-bound"``
    (``radius``, optional ``C``), ``"nonlinear"`` (``g = "module:function"``,
    ``g(x) <= 0``) or ``"domain"`` (no constraint). A set may also be a string
    naming another set: ``X2 = "velocity"``. ``X1`` is the near-term set;
    ``X2`` the tail set (omitted or ``"domain"``: the tail is unconstrained).
``[horizon]``
    ``N``, ``Ntilde`` with ``N >= 2`` and ``2 <= Ntilde <= N``.
``[[schedule]]``
    Instead of ``[horizon]``: the general multiple-constraint-horizon problem,
    segments ``set = NAME`` (or ``"domain"`` or an inline table), ``length``,
    optional ``label``, in order over ``x_1 .. x_N``.
``[simulation]``
    ``x0``, ``steps`` (default 200), ``tol`` (default 1e-6), ``warm_start``.
``[solver]``
    ``backend`` (``daqp``, ``osqp``, ``ipopt``), ``aux_backend``,
    ``[solver.options]`` passed to the backend.
``[certify]``
    The fields of :class:`~hcmpc.certificates.options.CertifyOptions`, with
    the same names as the Python keywords and the ``hcmpc certify`` flags:
    ``mode`` (``"a-priori"``/``"a-posteriori"``), ``method`` (``"auto"``,
    ``"exact"``, ``"global"``, ``"estimate"``), ``sigma = [s1, s2, s3, s4]``
    each in (0, 1), ``delta`` (``"direct"``/``"holdability"``),
    ``holdability_c`` (>= 1), ``epsilon`` (> 0), ``threshold`` (>= 0),
    ``steps``, ``samples``, ``confidence``, ``seed``, ``tolerance``,
    ``time_limit``, ``discard``, ``baseline``, ``simulate``.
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
from hcmpc.config.settings import SimulationSettings, SolverSettings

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
