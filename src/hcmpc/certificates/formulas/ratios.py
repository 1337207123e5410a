"""The pointwise ratios every certificate extremises, and the auxiliary solves they need.

At a state ``x_k`` the certificates read optimal solutions of several problems,
each solved at a state of another one's optimiser. They form a small tree of
**nodes** rooted at ``x_k``:

========== ========================== ====================================
node        problem                    solved at
========== ========================== ====================================
``hc``      eq:VN_Ntilde ``(N, Nt)``   ``x_k``
``hc_next`` eq:VN_Ntilde ``(N, Nt)``   ``x_{k+1} = x_h^*(1|x_k)``
``tail_s``  ``V_Nt^Nt``                ``x_s = x_h^*(N-Nt+1|x_k)``
``short_s`` ``V_{Nt-1}`` (eq:VN)       ``x_s``
``uc_s``    ``V_Nt`` (eq:VN)           ``x_s``
``tail_p``  ``V_Nt^Nt``                ``x_p = x_h^*(N-Nt|x_{k+1})``
``short_p`` ``V_{Nt-1}``               ``x_p``
``uc_p``    ``V_Nt``                   ``x_p``
``c2[n]``   ``V_{Nt-n}``               ``x_d^*(n|x_s)`` of ``short_s``
``tail_x``  ``V_Nt^Nt``                ``x_k`` (baseline eq:ass1eq1LCSS)
``short_x`` ``V_{Nt-1}``               ``x_k``
``lcss[n]`` ``V_n^Nt``                 ``x_h^*(N-n|x_k)`` (eq:ass1eq2LCSS)
========== ========================== ====================================

A :class:`Ratio` names the nodes it reads (``needs``) and computes
``(numerator, denominator)`` from an *evaluation*: pointwise evaluations
return numbers (:mod:`hcmpc.certificates.evidence.decomposition`); the global method
evaluates the same function on the affine laws of a cell of the explicit
partition and gets quadratic forms (:mod:`hcmpc.certificates.bounds.partition`). Each
ratio is therefore written once.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

#: ``(problem key, parent node or None for x_k, predicted-state index in the parent)``
NodeSpec = tuple[tuple, str | None, int]


def nodes(N: int, Nt: int) -> dict[str, NodeSpec]:
    """Every node of the ``(N, Ntilde)`` certificates (see the module docstring)."""
    hc, tail, short, full = ("hc", N, Nt), ("hc", Nt, Nt), ("uc", Nt - 1), ("uc", Nt)
    s, p = N - Nt + 1, N - Nt
    spec: dict[str, NodeSpec] = {
        "hc": (hc, None, 0),
        "hc_next": (hc, "hc", 1),
        "tail_s": (tail, "hc", s),
        "short_s": (short, "hc", s),
        "uc_s": (full, "hc", s),
        "tail_p": (tail, "hc_next", p),
        "short_p": (short, "hc_next", p),
        "uc_p": (full, "hc_next", p),
        "tail_x": (tail, None, 0),
        "short_x": (short, None, 0),
    }
    for n in range(1, Nt):
        spec[f"c2[{n}]"] = (("uc", Nt - n), "short_s", n)
    for n in range(Nt, N + 1):
        spec[f"lcss[{n}]"] = (("hc", n, Nt), "hc", N - n)
    return spec


def closure(spec: dict[str, NodeSpec], names: tuple[str, ...]) -> tuple[str, ...]:
    """``names`` with every ancestor, parents first (the order to solve them in)."""
    out: list[str] = []

    def add(name: str) -> None:
        parent = spec[name][1]
        if parent is not None:
            add(parent)
        if name not in out:
            out.append(name)

    for name in names:
        add(name)
    return tuple(out)


class Evaluation(Protocol):
    """What a ratio reads: numbers pointwise, quadratic forms on a cell of the partition."""

    N: int
    Ntilde: int

    def value(self, node: str) -> Any:
        """Optimal value of the node's problem."""

    def stage_cost(self, node: str, n: int) -> Any:
        """``l(x^*(n), u^*(n))`` along the node's optimiser."""


@dataclass(frozen=True)
class Ratio:
    """A pointwise ratio ``numerator / denominator`` and the nodes it needs.

    Attributes
    ----------
    name : str
    needs : tuple of str
        Nodes read (their ancestors are added automatically).
    fn : callable
        ``fn(evaluation) -> (numerator, denominator)``.
    equation : str
        The paper's ``\\label`` the ratio comes from.
    """

    name: str
    needs: tuple[str, ...]
    fn: Callable[[Evaluation], tuple[Any, Any]]
    equation: str

    def __call__(self, e: Evaluation) -> tuple[Any, Any]:
        return self.fn(e)


def _rdp(e: Evaluation) -> tuple[Any, Any]:
    return e.value("hc") - e.value("hc_next"), e.stage_cost("hc", 0)


def _implicit_alpha(e: Evaluation) -> tuple[Any, Any]:
    return e.value("tail_s") - e.value("short_s"), e.stage_cost("hc", 0)


def _implicit_omega(e: Evaluation) -> tuple[Any, Any]:
    return e.value("tail_p") - e.value("short_p"), e.stage_cost("hc", 0)


def _delta(e: Evaluation) -> tuple[Any, Any]:
    return e.value("tail_s") - e.value("uc_s"), e.value("uc_s")


def _kappa(e: Evaluation) -> tuple[Any, Any]:
    return e.stage_cost("hc_next", 0), e.stage_cost("hc", 0)


def _lcss_eq1(e: Evaluation) -> tuple[Any, Any]:
    return e.value("tail_x"), e.value("short_x")


def _c1(n: int) -> Callable[[Evaluation], tuple[Any, Any]]:
    return lambda e: (e.stage_cost("hc", n), e.stage_cost("hc", 0))


def _c2(n: int) -> Callable[[Evaluation], tuple[Any, Any]]:
    node = "uc_s" if n == 0 else f"c2[{n}]"
    return lambda e: (e.value(node), e.stage_cost("hc", e.N - e.Ntilde))


def _c3(n: int) -> Callable[[Evaluation], tuple[Any, Any]]:
    return lambda e: (e.stage_cost("hc_next", n), e.stage_cost("hc_next", 0))


def _c4(n: int) -> Callable[[Evaluation], tuple[Any, Any]]:
    return lambda e: (e.stage_cost("uc_p", n), e.stage_cost("hc_next", e.N - e.Ntilde))


def _lcss_eq2(n: int) -> Callable[[Evaluation], tuple[Any, Any]]:
    return lambda e: (e.value(f"lcss[{n}]"), e.stage_cost("hc", e.N - n))


def ratio_set(N: int, Nt: int, baseline: bool = True) -> dict[str, Ratio]:
    """Every ratio the certificates of ``(N, Ntilde)`` extremise.

    ``c1[n]``..``c4[n]`` are the sigma-free parts of the Section VI-A constants
    (divided by the decay-rate powers in
    :func:`hcmpc.certificates.formulas.closed_form.sigma_constants`).
    ``c2[n]`` reads ``x_d^*(n|x_s)`` as the optimiser of ``V_{Nt-1}(x_s)`` including
    its terminal state (docs/reproduction.md). With ``baseline`` the ratios of the
    earlier constraint-horizon paper are included (``lcss_eq1``, ``lcss_eq2[i]``
    for ``n = Nt + i``).
    """
    out = {
        "rdp": Ratio("rdp", ("hc_next",), _rdp, "eq:dyn_prog"),
        "implicit_alpha": Ratio("implicit_alpha", ("tail_s", "short_s"), _implicit_alpha,
                                "opt_alpha"),
        "implicit_omega": Ratio("implicit_omega", ("tail_p", "short_p"), _implicit_omega,
                                "opt_omega"),
        "delta": Ratio("delta", ("tail_s", "uc_s"), _delta, "eq:VtildeVdiff1"),
        "kappa": Ratio("kappa", ("hc_next",), _kappa, "eq:kappa"),
    }
    for n in range(N - Nt + 1):
        out[f"c1[{n}]"] = Ratio(f"c1[{n}]", ("hc",), _c1(n), "bctr")
        out[f"c3[{n}]"] = Ratio(f"c3[{n}]", ("hc_next",), _c3(n), "lctr")
    for n in range(Nt):
        out[f"c2[{n}]"] = Ratio(f"c2[{n}]", ("uc_s" if n == 0 else f"c2[{n}]",), _c2(n),
                                "bunctr")
        out[f"c4[{n}]"] = Ratio(f"c4[{n}]", ("uc_p",), _c4(n), "blctr")
    if baseline:
        out["lcss_eq1"] = Ratio("lcss_eq1", ("tail_x", "short_x"), _lcss_eq1, "eq:ass1eq1LCSS")
        for i, n in enumerate(range(Nt, N + 1)):
            out[f"lcss_eq2[{i}]"] = Ratio(f"lcss_eq2[{i}]", (f"lcss[{n}]",), _lcss_eq2(n),
                                          "eq:ass1eq2LCSS")
    return out


#: which side of each ratio family a certificate reads ("inf", "sup" or both)
SIDES: dict[str, tuple[str, ...]] = {
    "rdp": ("inf", "sup"),
    "implicit_alpha": ("sup",),
    "implicit_omega": ("inf",),
    "delta": ("sup",),
    "kappa": ("inf",),
    "c1": ("sup",),
    "c2": ("sup",),
    "c3": ("inf",),
    "c4": ("inf",),
    "lcss_eq1": ("sup",),
    "lcss_eq2": ("sup",),
}


def sides(name: str) -> tuple[str, ...]:
    """The sides of ratio ``name`` that certificates read (``c1[2]`` -> ``("sup",)``)."""
    return SIDES[name.split("[", 1)[0]]
