"""hcmpc's private cache for :func:`hcmpc.sets.invariant.control_invariant_set`.

Entries are keyed by the content of ``A, B, X, U`` and the options. A hit is
used only after it passes the vertex check again and lies inside ``X``; a
malformed or failing entry counts as missing. An unusable cache directory
(:class:`~hcmpc.cache.CacheUnavailable`) means "compute without the cache",
logged once per computation.
"""

from __future__ import annotations

import logging
from dataclasses import fields
from typing import TYPE_CHECKING, Any

import numpy as np

from hcmpc.exceptions import ConfigError
from hcmpc.sets import _invariant_steps as steps
from hcmpc.sets import _polyhedra as poly
from hcmpc.sets.polyhedral import Polytope

if TYPE_CHECKING:
    from hcmpc.sets.invariant import InvariantSetOptions, InvariantSetResult

logger = logging.getLogger("hcmpc.sets.invariant")

#: cache folder and payload format of computed sets (bump when results change)
CACHE_KIND = "invariant-sets"
CACHE_FORMAT = 1


def key(A: np.ndarray, B: np.ndarray, Hx: np.ndarray, hx: np.ndarray, Hu: np.ndarray,
               hu: np.ndarray, opts: InvariantSetOptions,
               W: tuple[np.ndarray, np.ndarray] | None = None) -> str:
    """The content key of one computation (a robust one also hashes its disturbance set W)."""
    from hcmpc.cache import content_key

    data = [a.tolist() for a in (A, B, Hx, hx, Hu, hu)]
    if W is not None:
        data.append({"W": [W[0].tolist(), W[1].tolist()]})
    return content_key("control-invariant-set", CACHE_FORMAT, data,
                       {f.name: getattr(opts, f.name) for f in fields(opts)})


def load(p: steps.Problem, key: str,
                X: tuple[np.ndarray, np.ndarray]) -> tuple[InvariantSetResult | None, bool]:
    """``(result or None, whether the cache is usable)``; an unusable cache is logged once."""
    from hcmpc.cache import CacheUnavailable, load_json

    try:
        payload = load_json(CACHE_KIND, key)
    except CacheUnavailable as err:
        logger.warning("computing the invariant set without the cache: %s", err)
        return None, False
    return (_from_payload(p, payload, X) if isinstance(payload, dict) else None), True


def _from_payload(p: steps.Problem, payload: dict[str, Any],
                  X: tuple[np.ndarray, np.ndarray]) -> InvariantSetResult | None:
    """A cached result, verified again; None when malformed or no longer verified."""
    from hcmpc.sets.invariant import InvariantSetResult

    try:
        H = np.array(payload["H"], dtype=float)
        h = np.array(payload["h"], dtype=float)
        iterates = tuple(Polytope(np.array(Hi, float), np.array(hi, float), name=f"Omega_{i}")
                         for i, (Hi, hi) in enumerate(payload["iterates"]))
        V = poly.vertices(H, h)
        ok, margin = p.verify((H, h), V)
        if not ok or steps.crossing(X, V) > p.tol:  # not invariant, or not inside X
            return None
        fields_ = {k: payload[k] for k in ("iterations", "converged", "maximal", "method",
                                            "reason", "gap", "seconds")}
        nx = H.shape[1]
        return InvariantSetResult(
            H=H, h=h, n_facets=int(H.shape[0]), n_vertices=int(V.shape[0]),
            volume=poly.volume(H, h, V) if nx <= 3 else None, verified=True,
            margin=float(margin), iterates=iterates, from_cache=True, robust=p.robust,
            **fields_,
        )
    except (KeyError, TypeError, ValueError, ConfigError):
        return None  # a malformed entry counts as missing


def store(key: str, result: InvariantSetResult) -> None:
    from hcmpc.cache import CacheUnavailable, store_json

    payload = {k: v for k, v in result.to_dict().items()
               if k in ("H", "h", "iterations", "converged", "maximal", "method", "reason", "gap",
                        "seconds")}
    payload["iterates"] = [[P.H.tolist(), P.h.tolist()] for P in result.iterates]
    try:
        store_json(CACHE_KIND, key, payload)
    except CacheUnavailable as err:
        logger.warning("the invariant set was not cached: %s", err)
