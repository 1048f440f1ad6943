"""`python -m pixel_fans.envs`: the task table (name, change factor, schedule, modes, length)."""

from __future__ import annotations

import argparse

from pixel_fans.envs.registry import TASKS


def table() -> str:
    """The task table as aligned text."""
    rows = [("task", "change factor", "schedule", "observations", "steps")]
    for entry in TASKS.values():
        modes = "pixels (default), symbolic" if entry.pixels_default else "symbolic, pixels"
        rows.append((entry.name, entry.change, entry.schedule, modes, str(entry.episode_length)))
    widths = [max(len(row[col]) for row in rows) for col in range(4)]
    lines = ["  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=False)) + "  "
             + row[4] for row in rows]
    lines.insert(1, "-" * len(lines[0]))
    lines.append("")
    lines.append("gym:ID  any gymnasium env with a Box observation (symbolic, no known change "
                 "factor)")
    return "\n".join(lines)


def main() -> None:
    argparse.ArgumentParser(prog="python -m pixel_fans.envs", description=__doc__).parse_args()
    print(table())


if __name__ == "__main__":
    main()
