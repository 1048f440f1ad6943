"""The files of one run's recording: `recording.rrd`, then `recording.1.rrd`, `recording.2.rrd`...

Saving truncates the file and Rerun cannot append to an .rrd (concatenated files fail its CRC
check), so a resumed run records into the next free part under the first part's recording id;
the viewer pools files that share a recording id into one recording, so opening every part shows
the whole run.
"""

from __future__ import annotations

import re
from pathlib import Path


def unused_path(path: Path) -> Path:
    """`path`, or `STEM.N.rrd` with the lowest free N where it exists (a resumed run)."""
    candidate, number = path, 0
    while candidate.exists():
        number += 1
        candidate = path.with_name(f"{path.stem}.{number}{path.suffix}")
    return candidate


def recording_parts(first: Path) -> list[Path]:
    """`first` and the parts that resumed runs added beside it (`STEM.N.rrd`), in order."""
    pattern = re.compile(rf"^{re.escape(first.stem)}\.(\d+){re.escape(first.suffix)}$")
    numbered = sorted((int(match.group(1)), path) for path in first.parent.iterdir()
                      if (match := pattern.match(path.name)))
    return [first, *(path for _, path in numbered)]
