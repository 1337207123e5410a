"""``hcmpc invariant``: the maximal control invariant subset of a set of a config.

Only ``[model]``, ``[inputs]`` and ``[sets]`` of the file are read (and, with
``--disturbance``, its ``[disturbance]``), so a config without ``X1`` or
``[horizon]`` works too: compute ``X1`` first, then paste the printed table (or
point ``[sets.X1] kind = "invariant"`` at the set).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from hcmpc._io import atomic_path, atomic_write_text
from hcmpc._validate import did_you_mean
from hcmpc.cli._help import add_command
from hcmpc.cli._output import check_outputs, dumps, finalize
from hcmpc.config._fields import Table
from hcmpc.config._loader import read_toml, resolve_config_path
from hcmpc.config._models import parse_inputs, parse_model
from hcmpc.config._sets import DOMAIN, SetBuilder
from hcmpc.exceptions import ConfigError, HCMPCError
from hcmpc.cli._fieldflags import add_flags, keywords
from hcmpc.sets import Box
from hcmpc.sets.invariant import InvariantSetResult, control_invariant_set
from hcmpc.sets.options import InvariantSetOptions
from hcmpc.settings import DisturbanceSettings



def add_invariant_parser(sub: Any) -> argparse.ArgumentParser:
    """Register ``hcmpc invariant`` on the subparsers object ``sub``."""
    p = add_command(
        sub, "invariant", summary="maximal control invariant subset of a set (linear models)",
        description="Compute the maximal control invariant subset of the set --within NAME of "
                    "CONFIG for its linear model and [inputs], and print it as a TOML table "
                    "(H, h). Nonlinear models are out of scope for this exact computation.",
        examples=["hcmpc invariant double-integrator-invariant --within X --out X1.toml",
                  "hcmpc invariant examples/mass_spring_damper.toml --within X2 --json",
                  "hcmpc invariant examples/mass_spring_damper_field.toml --within X1 "
                  "--disturbance"])
    p.add_argument("config", help="a TOML file or the name of a built-in config")
    p.add_argument("--within", required=True, metavar="NAME",
                   help="the candidate set: a set of the file's [sets] (box, polytope, parts)")
    p.add_argument("--name", default="X1", help="table name of the printed set (default: X1)")
    p.add_argument("--out", default=None, metavar="FILE",
                   help="also write the result to FILE: JSON when FILE ends in .json, else TOML "
                        "(default: not written)")
    p.add_argument("--plot", default=None, metavar="FILE",
                   help="2-D models: draw X, the iterates and the result (format from the suffix; "
                        "default: no figure)")
    p.add_argument("--json", action="store_true", help="print one JSON object")
    p.add_argument("--disturbance", action="store_true",
                   help="the maximal robust control invariant subset for x+ = A x + B u + w, w in "
                        "the box of the config's [disturbance] (kind = \"uniform\"; default: no "
                        "disturbance)")
    add_flags(p, "invariant", (InvariantSetOptions,))
    p.add_argument("--no-cache", dest="no_cache", action="store_true",
                   help="compute without hcmpc's cache (default: cached by content hash)")
    p.add_argument("--debug", action="store_true", default=argparse.SUPPRESS,
                   help="show the traceback of errors (default: one line per error)")
    p.set_defaults(func=cmd_invariant)
    return p


def _options(args: argparse.Namespace) -> InvariantSetOptions:
    values = keywords(args, "invariant", InvariantSetOptions)
    try:
        return InvariantSetOptions(**values)
    except ConfigError as err:
        flag = InvariantSetOptions.field(err.field).flag if err.field in values else err.field
        raise ConfigError(flag, str(err).removeprefix(f"{err.field}: ")) from err


def compute(args: argparse.Namespace,
            progress: Any = None) -> tuple[Path, InvariantSetResult, tuple[str, ...] | None]:
    """Read the config's model, inputs and sets and compute the set (errors name the field);
    ``progress(message, fraction)`` follows the recursion. Also returns the ``[model]
    states`` names (``None`` when the config gives none)."""
    path = resolve_config_path(args.config)
    root = Table(read_toml(path), "")
    base_dir = path.resolve().parent
    model_t = root.table("model", required=True)
    assert model_t is not None  # required=True raises instead
    part = parse_model(model_t, base_dir)
    base = part.base
    inputs = parse_inputs(root.table("inputs"), part.dynamics.nu, base.inputs if base else None)
    predefined = {"X1": base.X1, "X2": base.X2} if base is not None else {}
    options = _options(args)
    builder = SetBuilder(root.table("sets"), part.dynamics.nx, predefined, base_dir,
                         dynamics=part.dynamics, inputs=inputs, cache=not args.no_cache)
    X = _within(builder, args.within)
    W = _disturbance(root, part.dynamics.nx) if args.disturbance else None
    try:
        result = control_invariant_set(part.dynamics, X, inputs, options, cache=not args.no_cache,
                                       progress=progress, disturbance=W)
    except ConfigError as err:
        where = {"within": "--within", "disturbance": "--disturbance"}.get(err.field, err.field)
        raise ConfigError(where, str(err).removeprefix(f"{err.field}: ")) from err
    return path, result, part.state_names


def _disturbance(root: Table, nx: int) -> Box:
    """``--disturbance``: the box ``W`` of the config's ``[disturbance]`` (uniform, bounded)."""
    from hcmpc.config._loader import parse_noise

    table = root.table("disturbance")
    if table is None:
        raise ConfigError("--disturbance", "needs a [disturbance] table with kind = \"uniform\", "
                                           "lower and upper (the box W)")
    settings = parse_noise(DisturbanceSettings, table, nx)
    if settings.distribution != "uniform":
        raise ConfigError("disturbance.kind", "a robust invariant set needs a bounded "
                                              "disturbance: kind = \"uniform\" with lower and "
                                              "upper (a gaussian one is unbounded)")
    return Box(np.asarray(settings.lower, float), np.asarray(settings.upper, float), name="W")


def _within(builder: SetBuilder, name: str) -> Any:
    """The candidate set ``--within NAME``: one of the config's sets (``domain`` is unbounded)."""
    known = builder.names()
    valid = f"--within takes one of the config's sets: {', '.join(known) or 'none defined'}"
    if name not in known:
        what = "'domain' is unbounded" if name == DOMAIN else \
            f"no set named {name!r}{did_you_mean(name, known)}"
        raise ConfigError("--within", f"{what}; {valid}")
    X = builder.named(name, "--within")
    if X is None:  # a set defined as the domain
        raise ConfigError("--within", f"sets.{name} is unbounded; {valid}")
    return X


def toml_text(result: InvariantSetResult, name: str, within: str) -> str:
    """The result as a commented, paste-ready ``[sets.NAME]`` table."""
    what = "robust control invariant (for every w in [disturbance])" if result.robust else \
        "control invariant"
    head = [f"# {what} subset of sets.{within}: {result.summary()}", f"# {result.reason}"]
    return "\n".join(head) + "\n" + result.to_toml(name)


def _polygon(rows: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    from hcmpc.sets._polyhedra import vertices

    V = vertices(*rows)
    if V.shape[0] == 0:
        return V
    center = V.mean(axis=0)
    order = np.argsort(np.arctan2(V[:, 1] - center[1], V[:, 0] - center[0]))
    return V[order]


def plot(result: InvariantSetResult, path: str | Path, within: str,
         state_names: Any = None) -> Path:
    """Draw :func:`invariant_figure` into ``path`` (atomically)."""
    fig = invariant_figure(result, within, state_names)
    fmt = Path(path).suffix.lstrip(".").lower() or "png"
    try:
        with atomic_path(path) as tmp:
            fig.savefig(tmp, format=fmt, dpi=120, bbox_inches="tight")
    except (OSError, ValueError) as err:
        raise HCMPCError(f"cannot write the figure {str(path)!r}: {err}") from err
    return Path(path)


def invariant_figure(result: InvariantSetResult, within: str, state_names: Any = None) -> Any:
    """X, the outer iterates and the result of a 2-D computation; axes named by ``[model]
    states`` (``state_names``) when the config gives them, else ``x[0]``, ``x[1]``."""
    if result.dim != 2:
        raise ConfigError("--plot", f"the figure is drawn for 2-D states only; this model has "
                          f"nx = {result.dim}")
    from matplotlib import colormaps
    from matplotlib.figure import Figure
    from matplotlib.patches import Polygon

    from hcmpc.plots import _names

    fig = Figure(figsize=(5.5, 4.5))
    ax = fig.subplots()
    X = _polygon((result.iterates[0].H, result.iterates[0].h))
    ax.add_patch(Polygon(X, closed=True, facecolor="0.92", edgecolor="0.3",
                         label=f"candidate X (sets.{within})"))
    inner = result.iterates[1:]
    for i, P in enumerate(inner):
        pts = _polygon((P.H, P.h))
        if pts.shape[0] >= 2:
            shade = colormaps["viridis"](0.15 + 0.7 * i / max(len(inner) - 1, 1))
            ax.add_patch(Polygon(pts, closed=True, fill=False, edgecolor=shade, linewidth=0.8,
                                 label="iterates Omega_k" if i == 0 else None))
    R = _polygon((result.H, result.h))
    kind = "robust control invariant set" if result.robust else "control invariant set"
    label = f"maximal {kind}" if result.maximal else f"{kind} (inner)"
    ax.add_patch(Polygon(R, closed=True, facecolor="tab:blue", alpha=0.35, edgecolor="tab:blue",
                         linewidth=1.5, label=label))
    ax.autoscale_view()
    names = _names(state_names, 2, "x")
    ax.set_xlabel(names[0])
    ax.set_ylabel(names[1])
    ax.set_title(f"{result.n_facets} facets, {result.iterations} iterations ({result.method})",
                 fontsize=9)
    ax.legend(loc="best", fontsize=8)
    return fig


def cmd_invariant(args: argparse.Namespace) -> int:
    from hcmpc.cli._progress import Reporter
    from hcmpc.config._imports import current_policy

    config = resolve_config_path(args.config)
    check_outputs({"--out": args.out, "--plot": args.plot}, {"config file": config},
                  [config.resolve().parent, *current_policy().code_dirs])
    with Reporter("invariant") as progress:
        progress.stage(f"control invariant subset of {args.within}")
        path, result, state_names = compute(args, progress.fraction)
    payload = finalize({"command": "invariant", "config": str(path), "within": args.within,
                        **result.to_dict()})
    text = toml_text(result, args.name, args.within)
    print(dumps(payload) if args.json else text, end="\n" if args.json else "", flush=True)
    code = 0
    if args.out is not None:  # after the result is printed: a failed write loses nothing
        body = dumps(payload) + "\n" if str(args.out).endswith(".json") else text
        try:
            atomic_write_text(args.out, body)
        except OSError as err:
            print(f"hcmpc: error: cannot write {str(args.out)!r}: {err.strerror or err}; the "
                  "result was printed above", file=sys.stderr)
            code = 1
    if args.plot is not None:
        plot(result, args.plot, args.within, state_names)
    return code
