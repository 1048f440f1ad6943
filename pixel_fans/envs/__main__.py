"""`python -m pixel_fans.envs`: the task table (name, change factor, schedule, modes, length,
options with their defaults, read from each env's constructor)."""

from __future__ import annotations

import argparse

from pixel_fans.envs.registry import TASKS


def table() -> str:
    """The task table as aligned text."""
    rows = [("task", "change factor", "schedule", "observations", "steps", "--task-options")]
    for entry in TASKS.values():
        modes = "pixels (default), symbolic" if entry.pixels_default else "symbolic, pixels"
        rows.append((entry.name, entry.change, entry.schedule, modes, str(entry.episode_length),
                     ", ".join(f"{key}={value}" for key, value in entry.options.items())))
    widths = [max(len(row[col]) for row in rows) for col in range(5)]
    lines = ["  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=False))
             + "  " + row[5] for row in rows]
    lines = [line.rstrip() for line in lines]
    lines.insert(1, "-" * max(len(line) for line in lines))
    lines.append("")
    lines.append("gym:ID  any gymnasium env with Box actions, symbolic (a flat Box observation) "
                 "or pixels (rgb_array frames); its info['theta'], if any, are its change "
                 "factors; --task-options go to gym.make")
    return "\n".join(lines)


def main() -> None:
    argparse.ArgumentParser(prog="python -m pixel_fans.envs", description=__doc__).parse_args()
    print(table())


if __name__ == "__main__":
    main()
