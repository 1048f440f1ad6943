"""Copy the committed reports' final-return tables into README.md, between its results markers.

    .venv/bin/python scripts/readme_results.py           # rewrite the block
    .venv/bin/python scripts/readme_results.py --check   # exit 1 where the README is stale

Each report folder of `REPORTS` was written by `python -m pixel_fans.report` (its summary.md is
the table of its report.md), `STRUCTURE` by `python -m pixel_fans.bench.structure --out` (its
summary.md is the table of its scores.json); `tests/test_readme_results.py` checks that the
README holds them and that they are what their commands make of the committed data.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
REPORTS: tuple[str, ...] = ("docs/results/table_a1_cpu",)
"""Report folders whose tables the README shows, in order."""
STRUCTURE = "docs/results/structure"
"""The structure benchmark's folder, whose table follows the reports'."""
START = "<!-- results: written by scripts/readme_results.py from the reports below -->"
END = "<!-- end of results -->"


def readme_block(root: Path = ROOT) -> str:
    """The block between the markers: each report's table and a link to the report."""
    parts = []
    for folder in REPORTS:
        table = (root / folder / "summary.md").read_text().strip()
        parts.append(f"{table}\n\nFrom [{folder}/report.md]({folder}/report.md) (Wilcoxon "
                     "tests, rliable aggregates, adaptation latency, curves).")
    # The links join the structure summary's lead-in (which ends with the colon that opens its
    # table), a line shorter than a paragraph of their own.
    lead_in, table = (root / STRUCTURE / "summary.md").read_text().strip().split("\n\n", 1)
    parts.append(f"{lead_in.removesuffix(':')}; per process in [{STRUCTURE}/report.txt]"
                 f"({STRUCTURE}/report.txt), read in `docs/structure.md`:\n\n{table}")
    return "\n\n".join(parts)


def rewritten(readme: str, block: str) -> str:
    """`readme` with `block` between the markers (which must be there, in order)."""
    start, end = readme.index(START) + len(START), readme.index(END)
    return f"{readme[:start]}\n{block}\n{readme[end:]}"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--check", action="store_true", help="only say whether it is stale")
    args = parser.parse_args()
    path = ROOT / "README.md"
    text = path.read_text()
    new = rewritten(text, readme_block())
    if args.check:
        if new != text:
            print("README.md's results are stale: run scripts/readme_results.py",
                  file=sys.stderr)
            return 1
        return 0
    path.write_text(new)
    return 0


if __name__ == "__main__":
    sys.exit(main())
