"""Tables and figures of the evaluation: Table I beside the paper's, Fig. 6, robustness plots."""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

__all__ = [
    "PAPER_TABLE1",
    "table1_markdown",
    "table1_latex",
    "comparison_markdown",
    "draw_fig6",
    "plot_robustness",
    "within_paper",
]

PAPER_TABLE1 = {
    "max_abs": {"x_cm": 3.800, "y_cm": 3.642, "theta_deg": 6.200},
    "mae": {"x_cm": 0.822, "y_cm": 0.934, "theta_deg": 1.533},
    "rmse": {"x_cm": 0.896, "y_cm": 1.182, "theta_deg": 1.661},
}
"""Table I of the paper (90 hardware trials)."""

_ROW_NAMES = {"max_abs": "Max Abs. Error", "mae": "Mean Abs. Error", "rmse": "RMSE"}
_COLUMNS = (("x_cm", "X offset (cm)"), ("y_cm", "Y offset (cm)"), ("theta_deg", "θ offset (deg)"))


def within_paper(table: Mapping[str, Mapping[str, float]], fraction: float = 1.0) -> dict:
    """Per cell: is ours ≤ fraction × the paper's? (1.0: at or below; 0.5: half)."""
    return {row: {col: bool(table[row][col] <= fraction * PAPER_TABLE1[row][col] + 1e-12)
                  for col, _ in _COLUMNS} for row in _ROW_NAMES}  # fmt: skip


def table1_markdown(table: Mapping[str, Mapping[str, float]], label: str = "ours") -> str:
    """Table I in Markdown: each cell 'ours (paper)'."""
    lines = [
        f"| Error measure | {' | '.join(name for _, name in _COLUMNS)} |",
        "|---|---|---|---|",
    ]
    for row, name in _ROW_NAMES.items():
        cells = [f"{table[row][c]:.3f} ({PAPER_TABLE1[row][c]:.3f})" for c, _ in _COLUMNS]
        lines.append(f"| {name} | {' | '.join(cells)} |")
    return (
        f"Table I, {label} (paper's hardware figures in parentheses)\n\n" + "\n".join(lines) + "\n"
    )


def table1_latex(table: Mapping[str, Mapping[str, float]], label: str = "ours") -> str:
    """Table I as a LaTeX tabular in the paper's layout, ours beside the paper's."""
    theta = "$\\theta$"
    names = [n.replace("θ", theta) for _, n in _COLUMNS]
    head = " & ".join(
        ["\\textbf{Error Measure}"] + [f"\\textbf{{{n}}} ours / paper" for n in names]
    )
    rows = []
    for row, name in _ROW_NAMES.items():
        cells = [f"{table[row][c]:.3f} / {PAPER_TABLE1[row][c]:.3f}" for c, _ in _COLUMNS]
        rows.append(" & ".join([name, *cells]) + " \\\\\n\\hline")
    body = "\n".join(rows)
    return (
        f"% Table I, {label}\n\\begin{{tabular}}{{|c|c|c|c|}}\n\\hline\n{head} \\\\\n\\hline\n"
        f"{body}\n\\end{{tabular}}\n"
    )


def comparison_markdown(rows: Mapping[str, Mapping]) -> str:
    """One line per setting: success rate, then max / MAE / RMSE of X, Y, θ."""
    header = ("| setting | success | max X cm | max Y cm | max θ° | MAE X cm | MAE Y cm | MAE θ° "
              "| RMSE X cm | RMSE Y cm | RMSE θ° |")  # fmt: skip
    lines = [header, "|" + "---|" * 11]
    for name, summary in rows.items():
        t = summary["table1"]
        success = summary.get("success_rate")
        cells = [f"{success:.0%}" if success is not None else "90/90 (paper)"]
        for row in ("max_abs", "mae", "rmse"):
            cells += [f"{t[row][c]:.3f}" for c, _ in _COLUMNS]
        lines.append(f"| {name} | " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def draw_fig6(trials: Sequence[Mapping], path: str | Path, title: str = "") -> Path:
    """Fig. 6: start poses (left) and the magnified final poses with their offsets (right).

    `trials`: rows with start_x_m, start_y_m, start_theta_deg, final_x_m, final_y_m,
    final_theta_deg (as in trials.csv).
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    rows = list(trials)
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 5.2), gridspec_kw={"width_ratios": [1, 1.25]})
    sx = np.array([float(r["start_x_m"]) for r in rows])
    sy = np.array([float(r["start_y_m"]) for r in rows])
    st = np.radians([float(r["start_theta_deg"]) for r in rows])
    ax0.quiver(sx, sy, -np.sin(st), np.cos(st), color="tab:green", scale=18, width=0.006)
    ax0.plot(0, 1, "x", color="red", ms=12, mew=3)
    ax0.set_xlim(-0.45, 0.45)
    ax0.set_ylim(-0.4, 1.15)
    ax0.set_aspect("equal")
    ax0.set_xlabel("X (m)")
    ax0.set_ylabel("Y (m)")
    ax0.set_title("start poses (green) and target (red cross)")

    fx = np.array([float(r["final_x_m"]) for r in rows]) * 100
    fy = (np.array([float(r["final_y_m"]) for r in rows]) - 1.0) * 100
    ft = np.array([float(r["final_theta_deg"]) for r in rows])
    arrow = 0.6  # cm of arrow per unit heading vector
    ax1.quiver(fx, fy, -np.sin(np.radians(ft)) * arrow, np.cos(np.radians(ft)) * arrow,
               ft, cmap="coolwarm", angles="xy", scale_units="xy", scale=1, width=0.004,
               clim=(-7, 7))  # fmt: skip
    ax1.scatter(fx, fy, c="k", s=6, zorder=3)
    ax1.plot(0, 0, "x", color="red", ms=12, mew=3)
    lim = max(4.0, float(np.nanmax(np.abs(np.concatenate([fx, fy])))) * 1.15 + 0.5)
    ax1.set_xlim(-lim, lim)
    ax1.set_ylim(-lim, lim)
    ax1.set_aspect("equal")
    ax1.grid(alpha=0.3)
    ax1.set_xlabel("final X offset (cm)")
    ax1.set_ylabel("final Y offset (cm)")
    stats = (f"max |X| {np.nanmax(np.abs(fx)):.2f} cm, |Y| {np.nanmax(np.abs(fy)):.2f} cm, "
             f"|θ| {np.nanmax(np.abs(ft)):.2f}°")  # fmt: skip
    ax1.set_title(f"final poses, magnified (arrow: heading, colour: θ°)\n{stats}", fontsize=9)
    if title:
        fig.suptitle(title)
    return _save(fig, path, dpi=120)


def plot_robustness(sweep: Mapping[str, Mapping], path: str | Path) -> Path:
    """One panel per factor: success rate (top) and MAE X, θ (bottom) for each controller.

    `sweep`: factor → {"levels": [...], "unit": str, controller → [summary per level]}.
    """
    import matplotlib

    matplotlib.use("Agg", force=False)
    import matplotlib.pyplot as plt

    factors = list(sweep)
    fig, axes = plt.subplots(2, len(factors), figsize=(3.4 * len(factors), 5.6), squeeze=False)
    for j, factor in enumerate(factors):
        entry = sweep[factor]
        levels = entry["levels"]
        for name in entry["controllers"]:
            summaries = entry[name]
            axes[0, j].plot(levels, [s["success_rate"] for s in summaries], "o-", label=name)
            axes[1, j].plot(levels, [s["table1"]["mae"]["x_cm"] for s in summaries], "o-",
                            label=f"{name} X (cm)")  # fmt: skip
            axes[1, j].plot(levels, [s["table1"]["mae"]["theta_deg"] for s in summaries], "s--",
                            label=f"{name} θ (°)")  # fmt: skip
        axes[0, j].set_title(factor)
        axes[0, j].set_ylim(-0.05, 1.05)
        axes[1, j].set_xlabel(entry.get("unit", ""))
        axes[1, j].set_yscale("symlog", linthresh=1.0)
    axes[0, 0].set_ylabel("success rate")
    axes[1, 0].set_ylabel("MAE")
    axes[0, 0].legend(fontsize=7)
    axes[1, 0].legend(fontsize=6)
    return _save(fig, path, dpi=110)


def _save(fig, path: str | Path, dpi: int) -> Path:
    """Lay out, write and close a figure; returns its path."""
    import matplotlib.pyplot as plt

    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path
