"""Balanced work units of the global method (issue 31, item 4): two phases, sized by counts.

With ``unit_cells = K > 0`` a group's part of ``X1`` is not one unit but a tree of
small ones, every split decided from counts (never from timing), so the same
problem gives the same units everywhere:

- an **exploration unit** covers its pieces of the part with at most ``K`` cells
  (:func:`~hcmpc.certificates.bounds.partition.explore_pieces`, last piece first)
  and hands the pieces it did not reach on to at most :data:`BRANCH` exploration
  units (consecutive runs of its stack); the first unit of a part starts from the
  whole part (``g0p0e0``), its children are ``g0p0e0.0``, ``g0p0e0.1``, ...;
- once every exploration unit of a part is done, the cells of each are bounded by
  **bounding units** (``g0p0e0.1b0``, ...), consecutive runs of its cells of at most
  ``SIMPLICES_PER_CELL * K`` simplices (a cell with more is a unit of its own), the
  cells passed as data, each with the part's best ratio at a cell vertex as its
  ``seed`` (:func:`~hcmpc.certificates.bounds.bernstein.bound_sup`): a unit is proven
  against the part's best witness, as one unit over the whole part would be, not
  against its own (which would cost many more bisections where its cells lie far
  below the part's extreme).

The exploration of each piece is that of
:func:`~hcmpc.certificates.bounds.partition.explore` (same domain, same
tolerances), so the cells of all exploration units cover the part exactly as one
unit's would. Each bounding unit proves its sides over its cells, and the sides
over the part are the exact merge :func:`~hcmpc.certificates.bounds.units.merge_sides`
of them (a bound over a union is the extreme of the bounds over its members):
every bound stays proven within the tolerance of an attained value. A bounding
unit cannot start before the exploration units of its part, nor an exploration
unit before its parent: :func:`dependencies` gives that DAG from the keys alone,
for a projection of the makespan.
"""

from __future__ import annotations

import threading

import numpy as np

from hcmpc.certificates.bounds.bernstein import _ratios
from hcmpc.certificates.bounds.partition import (
    CellEvaluation,
    Domain,
    Leaf,
    Partition,
    explore_pieces,
)
from hcmpc.certificates.bounds.units import (
    BOUND,
    DONE,
    EXPLORE,
    Unit,
    UnitContext,
    UnitResult,
    _chain,
    bound_leaves,
    built_ratios,
)
from hcmpc.certificates.formulas.ratios import sides

#: exploration units a finished exploration unit hands its remaining pieces to (at most)
BRANCH = 8
#: simplices per cell of ``unit_cells`` a bounding unit may hold (a larger cell: its own unit)
SIMPLICES_PER_CELL = 8
#: a first-pass bounding unit may examine this many simplices per simplex of its own (at
#: most its share of the budget); the second pass shares what the first left
FIRST_PASS = 4
#: an exploration unit's children know the latest ``KNOWN_PER_CELL * unit_cells`` regions
#: of their lineage (so a piece in one of them is split along it, not explored again;
#: bounded and counted once, by the unit that found it)
KNOWN_PER_CELL = 4
#: passes over a part's bounding units after the first (each a join: see :func:`second_pass`)
PASSES = 4
#: a unit of a later pass is split into at most this many runs of cells
RETRY_SPLIT = 4

_DOMAINS: dict[tuple[str, int], Domain] = {}
_LOCK = threading.Lock()


def _domain(ctx: UnitContext, part: int) -> Domain:
    """The part as :func:`~.partition.explore` sees it (its size and tolerances), cached."""
    with _LOCK:
        key = (ctx.key, part)
        if key not in _DOMAINS:
            while len(_DOMAINS) >= 64:
                _DOMAINS.pop(next(iter(_DOMAINS)))
            _DOMAINS[key] = Domain.of(*ctx.parts[part])
        return _DOMAINS[key]


def explore_unit(ctx: UnitContext, unit: Unit, remaining: float) -> UnitResult:
    """At most ``ctx.unit_cells`` cells of the unit's pieces; the rest handed back as ``rest``."""
    domain = _domain(ctx, unit.part)
    stack = list(unit.pieces) if unit.pieces else [(domain.H, domain.h)]
    chain = _chain(ctx, ctx.groups[unit.group][0])
    found = explore_pieces(domain, stack, chain, ctx.max_pieces, max(remaining, 1.0),
                           max_leaves=ctx.unit_cells, known=unit.leaves)
    # its cells are counted by the bounding units (a region two exploration units meet once)
    return UnitResult(unit.key, DONE, {}, 0, found.pieces, found.slivers,
                      leaves=tuple(found.leaves), rest=tuple(found.rest),
                      extremes=vertex_extremes(ctx, unit.group, found.leaves))


def vertex_extremes(ctx: UnitContext, group: int,
                    leaves: list[Leaf]) -> dict[str, dict[str, tuple[float, np.ndarray]]]:
    """Per ratio and side, the extreme ratio at the vertices of the leaves' simplices, and where."""
    ratios = built_ratios(ctx)
    p = ctx.problem
    cells = [(leaf, np.vstack(leaf.simplices())) for leaf in leaves if leaf.simplices()]
    out: dict[str, dict[str, tuple[float, np.ndarray]]] = {}
    if not cells:
        return out
    X = np.vstack([V for _, V in cells])
    Z = np.column_stack([X, np.ones(X.shape[0])])
    counts = [V.shape[0] for _, V in cells]
    for name in ctx.groups[group][1]:
        forms = [ratios[name](CellEvaluation(p.N, p.Ntilde, leaf.laws)) for leaf, _ in cells]
        P1 = np.repeat(np.array([f[0].P for f in forms]), counts, axis=0)
        P2 = np.repeat(np.array([f[1].P for f in forms]), counts, axis=0)
        r = _ratios(Z, P1, P2)
        if not np.any(np.isfinite(r)):
            continue
        out[name] = {}
        for direction in sides(name):
            i = int(np.nanargmax(r) if direction == "sup" else np.nanargmin(r))
            out[name][direction] = (float(r[i]), X[i].copy())
    return out


def bound_unit(ctx: UnitContext, unit: Unit, remaining: float) -> UnitResult:
    """The group's ratios bounded over the unit's cells (the sides a checkpoint stores)."""
    names = ctx.groups[unit.group][1]
    ratios = built_ratios(ctx)
    p = ctx.problem
    part = Partition(list(unit.leaves), ctx.groups[unit.group][0], 0, 0.0)
    bounds = bound_leaves(part, {n: ratios[n] for n in names}, p.N, p.Ntilde, ctx.tolerance,
                          unit.budget or ctx.max_simplices, unit.seeds, unit.only or None)
    for name, by in unit.prior.items():  # a second pass: the sides it did not prove again
        for direction, bound in by.items():
            bounds.setdefault(name, {}).setdefault(direction, bound)
    cells = 0 if unit.only else len(unit.leaves)  # a later pass bounds cells counted already
    return UnitResult(unit.key, DONE, bounds, cells, 0, 0,
                      sum(b.simplices for by in bounds.values() for b in by.values()))


def next_units(ctx: UnitContext, unit: Unit, result: UnitResult) -> list[Unit]:
    """The exploration units a finished exploration unit hands its remaining pieces to.

    Piece ``i`` of its stack goes to child ``i mod BRANCH`` (the large pieces, at the
    bottom of the stack, spread over the children); each child knows the latest regions
    of its lineage (:data:`KNOWN_PER_CELL`, passed as its ``leaves``).
    """
    if unit.kind != EXPLORE or result.status != DONE or not result.rest:
        return []
    n = min(BRANCH, len(result.rest))
    known = (unit.leaves + result.leaves)[-KNOWN_PER_CELL * ctx.unit_cells:]
    return [Unit(f"{unit.key}.{i}", unit.group, unit.part, EXPLORE,
                 pieces=tuple(result.rest[i::n]), leaves=known) for i in range(n)]


def bounding_units(ctx: UnitContext, explored: list[tuple[Unit, UnitResult]]) -> list[Unit]:
    """The bounding units of one part's finished exploration units, in their order.

    Every unit's ``seeds`` are the part's extreme vertex ratios (the first on ties), and
    its simplex budget :data:`FIRST_PASS` times its simplices, at most its share of
    ``ctx.max_simplices`` by its simplices among the part's (:func:`second_pass`
    shares the rest): a side no unit can prove costs the part one budget, as one unit
    over the part would spend, not one per unit.
    """
    seeds: dict[str, dict[str, tuple[float, np.ndarray]]] = {}
    for _, result in explored:
        for name, by in result.extremes.items():
            for direction, (value, state) in by.items():
                best = seeds.setdefault(name, {}).get(direction)
                better = best is None or (value > best[0] if direction == "sup"
                                          else value < best[0])
                if better:
                    seeds[name][direction] = (value, state)
    seen: set[tuple] = set()
    chunks = [(unit, j, chunk) for unit, result in explored
              for j, chunk in enumerate(_chunks(_new(result.leaves, seen), ctx.unit_cells))]
    counts = [sum(len(leaf.simplices()) for leaf in chunk) for *_, chunk in chunks]
    total = max(1, sum(counts))
    return [Unit(f"{unit.key}b{j}", unit.group, unit.part, BOUND, leaves=chunk, seeds=seeds,
                 budget=max(1, min(FIRST_PASS * n, -(-ctx.max_simplices * n // total))))
            for (unit, j, chunk), n in zip(chunks, counts)]


def _new(leaves: tuple, seen: set[tuple]) -> tuple:
    """The leaves whose region no earlier exploration unit of the part found (``seen``).

    Exploration units of one part meet the same regions where their pieces meet: each
    region is bounded once, by the first unit (in unit order) that found it.
    """
    out = tuple(leaf for leaf in leaves if leaf.key not in seen)
    seen.update(leaf.key for leaf in out)
    return out


def _chunks(leaves: tuple, cells: int) -> list[tuple]:
    """Consecutive runs of ``leaves`` of at most ``SIMPLICES_PER_CELL * cells`` simplices."""
    cap = SIMPLICES_PER_CELL * cells
    out: list[list] = []
    size = 0
    for leaf in leaves:
        n = len(leaf.simplices())
        if not out or size + n > cap:
            out.append([])
            size = 0
        out[-1].append(leaf)
        size += n
    return [tuple(c) for c in out]


def second_pass(ctx: UnitContext, latest: list[tuple[Unit, UnitResult]],
                used: dict[tuple[str, str], int], last: bool = False) -> list[Unit]:
    """Units that prove again the sides the last pass over one part left unproven.

    ``latest``: the last version of each bounding unit of the part, ``used``: the
    simplices every pass so far examined, per side. Per side, the budget not used
    (``ctx.max_simplices - used``) is shared equally by the units that left it
    unproven, each seeded with the best witness found over the part so far (a unit
    proven against a witness far below the part's extreme needs many more
    bisections), and each split into at most :data:`RETRY_SPLIT` runs of its cells
    with that share each (a side no pass can prove uses the budget up in few passes).
    The ``last`` pass (after :data:`PASSES`, or once a side's budget is used up) gives
    every unit still open a whole budget, ``ctx.max_simplices``, unsplit, as one unit
    over the part has for it: a side that one proves within its budget is not left open
    for want of budget here (a side no pass can prove costs that budget once more, on
    each unit still open, in parallel). ``g0p0e0.3b1r0``, ``g0p0e0.3b1r1``, ... replace ``g0p0e0.3b1`` in the
    merge (and ``...b1r0r0`` those, up to :data:`PASSES`); their other sides are those
    of the unit they replace.
    """
    open_: dict[tuple[str, str], list[int]] = {}
    best: dict[str, dict[str, tuple[float, np.ndarray]]] = {}
    for i, (unit, result) in enumerate(latest):
        for name, by in result.sides.items():
            for direction, bound in by.items():
                if not bound.proven:
                    open_.setdefault((name, direction), []).append(i)
                old = best.setdefault(name, {}).get(direction, unit.seeds.get(name, {}).get(
                    direction))
                if old is None or (bound.witness_state is not None and (
                        bound.witness_value > old[0] if direction == "sup"
                        else bound.witness_value < old[0])):
                    best[name][direction] = (bound.witness_value, bound.witness_state)
    # the budget used up (or the passes) with a side still open: the last pass
    last = last or any(used.get(side, 0) + len(units) >= ctx.max_simplices
                       for side, units in open_.items())
    only: dict[int, dict[tuple[str, str], int]] = {}
    for side, units in open_.items():
        left = ctx.max_simplices - used.get(side, 0)
        share = ctx.max_simplices if last else left // len(units)
        for i in units:
            only.setdefault(i, {})[side] = share
    out = []
    for i, budgets in sorted(only.items()):
        unit, result = latest[i]
        for j, (leaves, _) in enumerate(_runs(unit.leaves, 1 if last else RETRY_SPLIT)):
            out.append(Unit(f"{unit.key}r{j}", unit.group, unit.part, BOUND, leaves=leaves,
                            seeds=best, prior=result.sides, only=dict(budgets)))
    return out


def _runs(leaves: tuple, parts: int) -> list[tuple[tuple, int]]:
    """``leaves`` in at most ``parts`` consecutive runs of about equal simplices, with them."""
    sizes = [len(leaf.simplices()) for leaf in leaves]
    total = max(1, sum(sizes))
    out: list[tuple[list, int]] = []
    done = 0
    for leaf, n in zip(leaves, sizes):
        if not out or (done >= total * len(out) / parts and len(out) < parts):
            out.append(([], 0))
        out[-1][0].append(leaf)
        out[-1] = (out[-1][0], out[-1][1] + n)
        done += n
    return [(tuple(run), n) for run, n in out]


def grow(ctx: UnitContext, ran: list[Unit], units: list[Unit],
         results: dict[str, UnitResult]) -> list[Unit]:
    """The units the round ``ran`` leads to (appended to ``units``), those not in ``results``.

    The exploration units' children; for each part whose exploration units are all
    done, its bounding units; once those are done, its second pass
    (:func:`second_pass`). A part with a failed or unfinished unit gets no further
    units (its sides stay unproven). Units found in ``results`` (a resumed
    checkpoint) lead on at once.
    """
    fresh = [n for u in ran if u.key in results for n in next_units(ctx, u, results[u.key])]
    units.extend(fresh)
    while True:
        created = [n for g, p in sorted({(u.group, u.part) for u in units})
                   for n in _join(ctx, g, p, units, results)]
        if not created:
            return [u for u in fresh if u.key not in results]
        units.extend(created)
        fresh += created


def _join(ctx: UnitContext, g: int, p: int, units: list[Unit],
          results: dict[str, UnitResult]) -> list[Unit]:
    """The next units of part ``p`` of group ``g`` once a phase of it is done (or none)."""
    mine = [u for u in units if (u.group, u.part) == (g, p)]
    explore = [u for u in mine if u.kind == EXPLORE]
    if not all(u.key in results and results[u.key].status == DONE for u in explore):
        return []
    bounding = [u for u in mine if u.kind == BOUND]
    if not bounding:
        out = bounding_units(ctx, [(u, results[u.key]) for u in explore])
        for u in explore:  # the cells travel with the bounding units from here on
            r = results[u.key]
            results[u.key] = UnitResult(r.key, r.status, r.sides, r.cells, r.pieces, r.slivers,
                                        r.simplices, r.elapsed, r.reason, r.state, r.cpu)
        return out
    if not all(u.key in results and results[u.key].status == DONE for u in bounding):
        return []
    latest = current(bounding)
    used: dict[tuple[str, str], int] = {}
    for u in bounding:
        for name, by in results[u.key].sides.items():
            for direction, bound in by.items():
                if not u.only or (name, direction) in u.only:
                    used[name, direction] = used.get((name, direction), 0) + bound.simplices
    passes = max(u.key.count("r") for u in bounding)
    if passes >= PASSES or any(ctx.max_simplices in u.only.values() for u in bounding):
        return []  # the last pass is done
    return second_pass(ctx, [(u, results[u.key]) for u in latest], used,
                       last=passes == PASSES - 1)


def current(units: list[Unit]) -> list[Unit]:
    """The units the merge reads: all but the bounding units a later pass replaced."""
    keys = [u.key for u in units if u.kind == BOUND and "r" in u.key]
    gone = {k[:i] for k in keys for i, c in enumerate(k) if c == "r"}
    return [u for u in units if u.key not in gone]


def dependencies(keys: list[str]) -> dict[str, list[str]]:
    """Each unit's predecessors by the keys: an exploration unit's parent
    (``g0p0e0.3`` after ``g0p0e0``), a bounding unit its part's exploration units
    (``g0p0e0.3b1`` after every ``g0p0e...``), a unit of a later pass its part's units
    of the pass before (``g0p0e0.3b1r0`` after every ``g0p0e...b...`` without ``r``)."""
    stage: dict[tuple[str, int], list[str]] = {}

    def level(key: str) -> int:
        return -1 if "b" not in key else key.count("r")

    for key in keys:
        stage.setdefault((key.split("e", 1)[0], level(key)), []).append(key)
    out: dict[str, list[str]] = {}
    for key in keys:
        if "b" in key:
            out[key] = stage.get((key.split("e", 1)[0], level(key) - 1), [])
        elif "." in key:
            out[key] = [key.rsplit(".", 1)[0]]
        else:
            out[key] = []
    return out
