"""`python -m pixel_fans.report RESULTS... --out DIR`: tables, curves and latencies of finished
runs, from their result folders alone (`python -m pixel_fans.sweep` writes them).

    python -m pixel_fans.report results/table_a1 --out docs/results/table_a1

writes DIR/report.md (the Table A1-style table with the paper's values, the normalised score
and Wilcoxon tests; rliable's IQM and probability of improvement; FANS-RL's adaptation
latency), DIR/final_returns.csv and DIR/curves.png. A rerun on the same results writes the same
report.md byte for byte. Exit status: 0 written; 2 bad input (no finished runs there).
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Sequence
from pathlib import Path
from typing import NoReturn

PROG = "python -m pixel_fans.report"


class _Parser(argparse.ArgumentParser):
    def error(self, message: str) -> NoReturn:
        self.exit(2, f"pixel_fans.report: error: {message} (see --help)\n")


def main(argv: Sequence[str] | None = None) -> int:
    parser = _Parser(prog=PROG, description=(__doc__ or "").split("\n\n")[0])
    parser.add_argument("results", nargs="+", type=Path,
                        help="result folders (a sweep's --out, or single run results)")
    parser.add_argument("--out", type=Path, required=True, help="report folder to write")
    parser.add_argument("--title", default="FANS-RL against SAC and the Oracle",
                        help="the report's heading")
    args = parser.parse_args(sys.argv[1:] if argv is None else argv)
    missing = [str(folder) for folder in args.results if not folder.is_dir()]
    if missing:
        parser.error(f"no such folder: {', '.join(missing)}")
    from pixel_fans.report.write import write_report

    command = " ".join([PROG, *map(str, args.results), "--out", str(args.out),
                        *(["--title", repr(args.title)] if args.title != parser.get_default(
                            "title") else [])])
    try:
        report = write_report(args.results, args.out, args.title, command)
    except ValueError as error:
        print(f"pixel_fans.report: error: {error}", file=sys.stderr)
        return 2
    print(f"pixel_fans.report: wrote {report}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
