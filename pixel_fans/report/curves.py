"""Learning curves, the paper's layout (Fig. A4 / A11): one panel per task, evaluation return
against policy steps, a line per method with its 95% confidence band over seeds."""

from __future__ import annotations

import math
from pathlib import Path

from pixel_fans.report.paper import TABLE_A1
from pixel_fans.report.stats import TaskRow, curve_band

COLOURS = {"oracle": "tab:green", "sac": "tab:blue", "fans": "tab:red"}
"""The paper's: the Oracle, SAC and FANS-RL ("Ours"); other labels take the next colours."""
NAMES = {"oracle": "Oracle", "sac": "SAC", "fans": "FANS-RL"}


def plot_curves(rows: list[TaskRow], methods: list[str], path: Path) -> None:
    """One PNG of every task's curves (Agg, no timestamp: a rerun writes the same file)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    columns = min(len(rows), 4)
    lines = math.ceil(len(rows) / columns)
    figure, axes = plt.subplots(lines, columns, figsize=(4.2 * columns, 3.2 * lines),
                                squeeze=False)
    others = iter(f"C{index}" for index in range(3, 10))
    colours = {label: COLOURS.get(label) or next(others, "black") for label in methods}
    for axis, row in zip(axes.flat, rows, strict=False):
        for label in methods:
            if label not in row.curves:
                continue
            steps, mean, half = curve_band(row.curves[label])
            axis.plot(steps, mean, color=colours[label], label=NAMES.get(label, label))
            axis.fill_between(steps, mean - half, mean + half, color=colours[label], alpha=0.2,
                              linewidth=0)
        title = TABLE_A1[row.task][0] if row.task in TABLE_A1 and not row.pixels else row.label
        axis.set_title(title, fontsize=10)
        axis.set_xlabel("policy steps")
        axis.set_ylabel("evaluation return")
        axis.grid(alpha=0.3)
    for axis in list(axes.flat)[len(rows):]:
        axis.set_visible(False)
    handles, labels = axes.flat[0].get_legend_handles_labels()
    figure.legend(handles, labels, loc="lower center", ncol=len(labels), frameon=False)
    figure.tight_layout(rect=(0, 0.06, 1, 1))
    figure.savefig(path, dpi=100, metadata={"Software": None})
    plt.close(figure)
