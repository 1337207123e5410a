"""Draw docs/figures/horizon.svg: the constraint horizons of HC-MPC and its auxiliary problems.

Run:  python tools/horizon_figure.py [OUT]   (default docs/figures/horizon.svg)
"""

import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import FancyBboxPatch  # noqa: E402

N, NT = 8, 3
K1 = N - NT + 1  # last state in X1


def band(ax, k0, k1, y, h, alpha, dashed=False):
    ax.add_patch(FancyBboxPatch((k0 - 0.38, y - h / 2), k1 - k0 + 0.76, h,
                                boxstyle="round,pad=0.02,rounding_size=0.15",
                                fc=(0.17, 0.63, 0.17, alpha), ec="#2ca02c" if dashed else "none",
                                ls="--", lw=1))


def states(ax, ks, y, color, labels=True):
    for k in ks:
        ax.add_patch(plt.Circle((k, y), 0.24, color=color, zorder=3))
        if labels:
            ax.text(k, y, f"$x_{k}$", ha="center", va="center", color="white", fontsize=11,
                    zorder=4)
    for a, b in zip(ks[:-1], ks[1:]):
        ax.annotate("", (b - 0.27, y), (a + 0.27, y),
                    arrowprops={"arrowstyle": "->", "color": "0.25", "lw": 1.2})


def main(out: Path) -> None:
    fig, ax = plt.subplots(figsize=(10.5, 4.6))
    ax.set_xlim(-0.8, N + 0.8)
    ax.set_ylim(-3.0, 1.45)
    ax.set_aspect("equal")
    ax.axis("off")
    band(ax, 1, K1, 0, 0.8, 0.25)
    band(ax, K1 + 1, N, 0, 0.8, 0.08, dashed=True)
    ax.text((1 + K1) / 2, 0.62, r"$X_1$ (near term, control invariant) on $x_1 \ldots x_{N-\tilde N+1}$",
            ha="center", color="#1b5e20", fontsize=11)
    ax.text((K1 + 1 + N) / 2, 0.62, r"$X_2$ (tail) on $\tilde N - 1$ states",
            ha="center", color="#1b5e20", fontsize=11)
    states(ax, list(range(N + 1)), 0, "#1f77b4")
    ax.add_patch(plt.Circle((0, 0), 0.24, color="0.35", zorder=3))
    ax.text(0, 0, "$x_0$", ha="center", va="center", color="white", fontsize=11, zorder=4)
    for k in range(N):
        ax.text(k + 0.5, -0.6, f"$u_{k}$", ha="center", fontsize=10, color="0.25")
    ax.text(0, -0.95, "measured state", ha="center", fontsize=9, color="0.3")
    ax.text(K1, -0.95, r"$x_s = x_{N-\tilde N+1}$", ha="center", fontsize=10, color="#d62728")
    ax.text(N / 2, 1.15, rf"HC-MPC problem $V_N^{{\tilde N}}(x_0)$, drawn for $N = {N}$, "
            rf"$\tilde N = {NT}$; the controller applies $u_0$ and re-solves at $x_1$",
            ha="center", fontsize=11)
    y = -1.75
    band(ax, K1, K1, y, 0.62, 0.25)
    band(ax, K1 + 1, N, y, 0.62, 0.08, dashed=True)
    states(ax, list(range(K1, N + 1)), y, "#d62728", labels=False)
    ax.text(K1 - 0.5, y, r"$V_{\tilde N}^{\tilde N}(x_s)$:", ha="right", va="center", fontsize=11)
    ax.text(-0.7, -2.95, r"Auxiliary problems of the certificates: the tail problem "
            r"$V_{\tilde N}^{\tilde N}$ ($X_1$ on its first state, $X_2$ after) and the uniformly "
            r"constrained $V_M$ ($X_2$ on all $M$ states);" "\n"
            r"Lemma 3 reads $V_{\tilde N}^{\tilde N}(x_s) - V_{\tilde N-1}(x_s)$ over the first "
            r"stage cost $\ell(x_0, u_0)$.", fontsize=9.5, va="bottom")
    fig.savefig(out, bbox_inches="tight", metadata={"Date": None})


if __name__ == "__main__":
    main(Path(sys.argv[1]) if len(sys.argv) > 1 else Path(__file__).resolve().parents[1]
         / "docs" / "figures" / "horizon.svg")
