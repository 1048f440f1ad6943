"""The committed reports are what `python -m pixel_fans.report` (and `bench.structure
--rewrite`) make of the committed results, byte for byte, and the README's results block is what
`scripts/readme_results.py` makes of them."""

import importlib.util
import re
import shlex
from pathlib import Path

import pytest

from pixel_fans.bench.structure import rewrite_results
from pixel_fans.report.write import REPORT, SUMMARY, write_report

ROOT = Path(__file__).resolve().parent.parent
_spec = importlib.util.spec_from_file_location("readme_results",
                                               ROOT / "scripts" / "readme_results.py")
assert _spec is not None and _spec.loader is not None
readme_results = importlib.util.module_from_spec(_spec)
_spec.loader.exec_module(readme_results)


def test_the_readme_shows_the_committed_reports() -> None:
    readme = (ROOT / "README.md").read_text()
    assert readme_results.rewritten(readme, readme_results.readme_block()) == readme


COMMITTED_REPORTS = sorted({*readme_results.REPORTS,
                            *(str(path.parent.relative_to(ROOT))
                              for path in (ROOT / "docs" / "results").glob(f"*/{REPORT}"))})
"""The README's reports and every other report committed under docs/results."""


@pytest.mark.parametrize("folder", COMMITTED_REPORTS)
def test_a_committed_report_is_regenerated_byte_for_byte(folder: str, tmp_path: Path,
                                                         monkeypatch: pytest.MonkeyPatch) -> None:
    committed = ROOT / folder / REPORT
    text = committed.read_text()
    found = re.search(r"Written by `([^`]*)`", text)
    assert found is not None
    command = found.group(1)
    words = shlex.split(command)
    assert words[:3] == ["python", "-m", "pixel_fans.report"]
    cut = words.index("--out")
    assert words[cut + 1] == folder  # the report was written where it is committed
    title = text.splitlines()[0].removeprefix("# ")
    monkeypatch.chdir(ROOT)  # the command's folders are relative to the repository
    write_report([Path(word) for word in words[3:cut]], tmp_path, title, command)
    assert (tmp_path / REPORT).read_bytes() == committed.read_bytes()
    assert (tmp_path / SUMMARY).read_bytes() == (ROOT / folder / SUMMARY).read_bytes()


def test_the_committed_structure_table_is_what_its_scores_make(tmp_path: Path) -> None:
    committed = ROOT / readme_results.STRUCTURE
    (tmp_path / "scores.json").write_bytes((committed / "scores.json").read_bytes())
    rewrite_results(tmp_path)
    for name in ("report.txt", "summary.md"):
        assert (tmp_path / name).read_bytes() == (committed / name).read_bytes(), name
