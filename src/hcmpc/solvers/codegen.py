"""Code generation front of the compiled backends: C source of CasADi functions and the cache.

The stage-wise layout and the NLP/QP functions the compiled backends generate
live in the transcription package (:mod:`hcmpc.transcription.structured`,
:mod:`hcmpc.transcription.structured_qp`, :mod:`hcmpc.transcription.sqp_kernels`);
the compile cache itself in :mod:`hcmpc.compilation` (private, hash-verified,
self-healing). This module keeps their shared entry points under one name.
"""

from __future__ import annotations

from collections.abc import Sequence

import casadi as ca

from hcmpc.compilation import (
    DEFAULT_FLAGS,
    CompiledLibrary,
    cache_dir,
    compile_library,
    find_compiler,
)
from hcmpc.transcription.structured import QP_INF, StructuredOCP

__all__ = ["DEFAULT_FLAGS", "QP_INF", "CompiledLibrary", "StructuredOCP", "cache_dir",
           "compile_library", "find_compiler", "generate_source"]


def generate_source(functions: Sequence[ca.Function], name: str) -> str:
    """C source of ``functions`` in one translation unit (no header)."""
    gen = ca.CodeGenerator(f"{name}.c", {"with_header": False})
    for fun in functions:
        gen.add(fun)
    return gen.dump()
