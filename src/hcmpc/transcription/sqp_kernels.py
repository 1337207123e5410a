"""Stage kernels of the compiled SQP and the library that holds them with the SQP loop.

One library per *kernel set*, not per horizon: the dynamics kernel
``hc_sqp_dyn(x, u) -> (f, [A B], grad l, hess l, l)`` and one kernel per
constraint leaf of the problem (``(x, u) -> (c, dc/d(x, u))``: own rows read
``x`` only, linked rows ``g(x, f(x, u))``, a polytopic input set ``H u - h``),
all dense, compiled with the problem-independent loop of
:mod:`hcmpc.transcription._sqp_driver`. Which kernels act on which stage, and
the bounds, are data passed when a solver is created, so every horizon of a
problem family (``V_M`` for every ``M``, HC problems at any ``(N, Ntilde)``)
with the same constraint leaves loads the same cached library: the C source is
identical, and the compile cache (:func:`hcmpc.compilation.compile_library`)
is keyed by its SHA-256.
"""

from __future__ import annotations

import ctypes
import logging
import os
import weakref
from dataclasses import dataclass
from typing import Any

import casadi as ca

from hcmpc.compilation import DEFAULT_FLAGS, CompiledLibrary, compile_library
from hcmpc.problem import OptimalControlProblem
from hcmpc.sets.polyhedral import Polytope
from hcmpc.transcription._sqp_driver import source as driver_source
from hcmpc.transcription.layout import StageLayout

log = logging.getLogger(__name__)

_CASADI_DIR = os.path.dirname(ca.__file__)


def hpipm_paths() -> tuple[str, list[str]] | None:
    """``(include dir, [libhpipm, libblasfeo])`` of the HPIPM that ships with CasADi, or None."""
    inc = os.path.join(_CASADI_DIR, "include")
    libs = [os.path.join(_CASADI_DIR, name) for name in ("libhpipm.so", "libblasfeo.so")]
    if not os.path.isfile(os.path.join(inc, "hpipm_d_ocp_qp_ipm.h")) \
            or not all(os.path.isfile(lib) for lib in libs):
        return None
    return inc, libs


@dataclass(frozen=True)
class KernelSet:
    """The kernels of one problem: which leaf is which kernel id, and the C source."""

    source: str
    leaves: tuple[Any, ...]  # Constraint leaves or the input Polytope, in kernel order
    rows: tuple[int, ...]
    sizes: tuple[int, int, int, int]  # max sz_arg, sz_res, sz_iw, sz_w

    def kernel_id(self, leaf: Any) -> int:
        for i, known in enumerate(self.leaves):
            if known is leaf:
                return i
        raise KeyError(leaf)


def _dyn_kernel(problem: OptimalControlProblem) -> ca.Function:
    nx, nu = problem.nx, problem.nu
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    xu = ca.vertcat(x, u)
    F = problem.dynamics.casadi_function()(x, u)
    cost = problem.cost.casadi_function()(x, u)
    H = ca.hessian(cost, xu)[0]
    outs = [F, ca.jacobian(F, xu), ca.gradient(cost, xu), H, cost]
    return ca.Function("hc_sqp_dyn", [x, u], [ca.densify(o) for o in outs])


def _leaf_kernel(problem: OptimalControlProblem, leaf: Any, index: int) -> ca.Function:
    nx, nu = problem.nx, problem.nu
    x, u = ca.SX.sym("x", nx), ca.SX.sym("u", nu)
    xu = ca.vertcat(x, u)
    if isinstance(leaf, Polytope) and leaf.dim == nu and leaf is problem.inputs:
        c = ca.mtimes(ca.DM(leaf.H), u) - ca.DM(leaf.h)
    elif leaf.links_previous:
        F = problem.dynamics.casadi_function()(x, u)
        c = ca.SX(leaf.expressions(x, F))
    else:
        c = ca.SX(leaf.expressions(x, x))
    return ca.Function(f"hc_sqp_k{index}", [x, u], [ca.densify(c), ca.densify(ca.jacobian(c, xu))])


#: kernel sets by (dynamics, cost, leaves): the problems of one family share them
_SETS: weakref.WeakKeyDictionary = weakref.WeakKeyDictionary()


def leaves_of(layout: StageLayout) -> list[Any]:
    """The constraint leaves of ``layout`` in order of first appearance (inputs first)."""
    out: list[Any] = []
    if layout.polytope_inputs:
        out.append(layout.problem.inputs)
    for st in layout.stages:
        for leaf in (*st.own, *st.linked):
            if not any(leaf is known for known in out):
                out.append(leaf)
    return out


def stage_kernels(layout: StageLayout, kset: KernelSet) -> list[list[int]]:
    """Kernel ids acting on each stage ``k = 0 .. N`` (input rows, own rows, linked rows)."""
    out = []
    for st in layout.stages:
        ids = []
        if layout.polytope_inputs and st.k < layout.N:
            ids.append(kset.kernel_id(layout.problem.inputs))
        ids += [kset.kernel_id(c) for c in st.own]
        if st.k < layout.N:
            ids += [kset.kernel_id(c) for c in st.linked]
        out.append(ids)
    return out


def kernel_set(layout: StageLayout) -> KernelSet:
    """The (cached) kernels and C source for ``layout``'s problem."""
    problem = layout.problem
    leaves = tuple(leaves_of(layout))
    per_dyn = _SETS.setdefault(problem.dynamics, {})
    key = (id(problem.cost), tuple(id(leaf) for leaf in leaves))
    found = per_dyn.get(key)
    if found is not None and found[0] is problem.cost \
            and all(a is b for a, b in zip(found[1], leaves)):
        return found[2]
    funs = [_dyn_kernel(problem)] + [_leaf_kernel(problem, leaf, i)
                                     for i, leaf in enumerate(leaves)]
    rows = tuple(int(f.size1_out(0)) for f in funs[1:])
    sizes = (max(int(f.sz_arg()) for f in funs), max(int(f.sz_res()) for f in funs),
             max(int(f.sz_iw()) for f in funs), max(int(f.sz_w()) for f in funs))
    gen = ca.CodeGenerator("hc_sqp.c", {"with_header": False})
    for fun in funs:
        gen.add(fun)
    table = ", ".join(f"hc_sqp_k{i}" for i in range(len(leaves))) or "0"
    row_table = ", ".join(str(r) for r in rows) or "0"
    source = (gen.dump() + "\n"
              + f"static const int HC_ROWS[] = {{{row_table}}};\n"
              + "typedef int (*hc_kernel_t)(const casadi_real**, casadi_real**, casadi_int*, "
              "casadi_real*, int);\n"
              + f"static hc_kernel_t HC_KERNELS[] = {{{table}}};\n" + driver_source())
    kset = KernelSet(source, leaves, rows, sizes)
    per_dyn[key] = (problem.cost, leaves, kset)
    return kset


class SQPLibrary:
    """The compiled SQP loop with one kernel set, loaded through ctypes."""

    def __init__(self, lib: CompiledLibrary) -> None:
        lib.verify()
        self.library = lib
        self.dll = ctypes.CDLL(str(lib.path))
        vp, ip, dp = ctypes.c_void_p, ctypes.c_int, ctypes.c_void_p
        self.dll.hc_sqp_create.restype = vp
        self.dll.hc_sqp_create.argtypes = [ip, ip, ip, vp, vp, dp, dp, dp, dp, vp, ip]
        self.dll.hc_sqp_free.restype = None
        self.dll.hc_sqp_free.argtypes = [vp]
        self.dll.hc_sqp_solve.restype = ip
        self.dll.hc_sqp_solve.argtypes = [vp] * 10


_LOADED: dict[str, SQPLibrary] = {}


def load_library(kset: KernelSet, flags: tuple[str, ...] = DEFAULT_FLAGS) -> SQPLibrary | None:
    """Compile (cached) and load the SQP library of ``kset``; None without compiler or HPIPM."""
    paths = hpipm_paths()
    if paths is None:
        log.info("the installed CasADi ships no HPIPM headers/libraries: the sqp backend "
                 "uses its fallback")
        return None
    inc, libs = paths
    lib = compile_library(kset.source, "hcmpc_sqp_kernels", (*flags, f"-I{inc}"),
                          libraries=(*libs, f"-Wl,-rpath,{_CASADI_DIR}"))
    if lib is None:
        return None
    loaded = _LOADED.get(lib.sha256)
    if loaded is None or loaded.library.path != lib.path:
        loaded = _LOADED[lib.sha256] = SQPLibrary(lib)
    return loaded
