"""The benchmark problems: which closed loops ``hcmpc bench`` runs."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.problem import HCMPCProblem, OptimalControlProblem

#: the paper's Table 1 (quadrotor, N = 17): mean and max solve time [ms] and closed-loop cost
PAPER_TABLE1 = {
    "N-Ntilde=3": {"mean_ms": 35.298, "max_ms": 96.314, "closed_loop_cost": 460.501},
    "N-Ntilde=7": {"mean_ms": 39.717, "max_ms": 135.491, "closed_loop_cost": 458.308},
    "N-Ntilde=11": {"mean_ms": 43.003, "max_ms": 163.233, "closed_loop_cost": 458.308},
    "N-Ntilde=15": {"mean_ms": 46.129, "max_ms": 148.353, "closed_loop_cost": 458.308},
    "full": {"mean_ms": 47.314, "max_ms": 195.672, "closed_loop_cost": 458.308},
}

BENCHMARKS = ("quadrotor", "double-integrator", "scalar")


@dataclass(frozen=True)
class Variant:
    """One closed loop: a problem family, the HC-MPC problem it solves and the start state."""

    label: str
    family: HCMPCProblem
    ocp: OptimalControlProblem
    x0: np.ndarray
    description: str

    @property
    def n_constrained(self) -> int:
        """Number of predicted states in the near-term set ``X1``."""
        first = self.ocp.schedule.segments[0]
        if len(self.ocp.schedule.segments) > 1 and \
                self.ocp.schedule.segments[1].constraint is first.constraint:
            return self.ocp.N
        return first.length


@dataclass(frozen=True)
class Case:
    """A benchmark: its variants, the one reported at the top level, and defaults."""

    name: str
    variants: tuple[Variant, ...]
    primary: str
    lq: bool


def make_case(name: str) -> Case:
    """The benchmark ``name`` (one of :data:`BENCHMARKS`)."""
    if name == "quadrotor":
        from hcmpc.examples import quadrotor

        N = 17
        variants = []
        for d in (3, 7, 11, 15):
            fam = quadrotor.problem(N, N - d)
            variants.append(Variant(f"N-Ntilde={d}", fam, fam.hc(), quadrotor.X0.copy(),
                                    f"HC-MPC N={N}, Ntilde={N - d}: X on x_1..x_{d + 1}"))
        fam = quadrotor.fully_constrained(N)
        variants.append(Variant("full", fam, fam.hc(), quadrotor.X0.copy(),
                                f"MPC N={N}: X on all {N} predicted states"))
        return Case(name, tuple(variants), "full", lq=False)
    if name == "double-integrator":
        from hcmpc.examples import double_integrator

        fam = double_integrator.problem(20, 10)
        v = Variant("N=20,Ntilde=10", fam, fam.hc(), double_integrator.X0.copy(),
                    "double integrator N=20, Ntilde=10 (velocity bound and CBFs)")
        return Case(name, (v,), v.label, lq=True)
    if name == "scalar":
        from hcmpc.examples import scalar

        fam = scalar.problem(5, 3)
        v = Variant("N=5,Ntilde=3", fam, fam.hc(), scalar.X0.copy(),
                    "scalar x+ = 1.5x + u, N=5, Ntilde=3")
        return Case(name, (v,), v.label, lq=True)
    return config_case(name)


def config_case(source: str) -> Case:
    """The benchmark of any configuration: its HC-MPC problem from its ``[simulation] x0``.

    Raises
    ------
    ConfigError
        ``source`` is neither a benchmark, a config file nor a built-in config,
        uses a K-segment schedule, or gives no ``x0``.
    """
    from hcmpc.config import load_config

    try:
        cfg = load_config(source)
    except ConfigError as err:
        raise ConfigError("bench.name", f"{source!r} is not a benchmark ({', '.join(BENCHMARKS)})"
                                        f" nor a readable config: {err}") from err
    if cfg.problem is None:
        raise ConfigError("schedule", "hcmpc bench times the two-horizon HC-MPC problem "
                                      "([horizon] N, Ntilde); this config uses a [[schedule]]")
    if cfg.simulation.x0 is None:
        raise ConfigError("simulation.x0", "hcmpc bench needs the closed loop's start state")
    fam = cfg.problem
    label = f"N={fam.N},Ntilde={fam.Ntilde}"
    v = Variant(label, fam, fam.hc(), np.asarray(cfg.simulation.x0, float).copy(),
                f"{cfg.ocp.name} of {source}")
    return Case(source, (v,), label, lq=fam.hc().is_linear_quadratic)
