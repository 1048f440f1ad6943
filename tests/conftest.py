"""Fixtures shared by the test packages (helpers they import live beside: `run_helpers`,
`fnvae_helpers`, `robustness_envs`)."""

from pathlib import Path

import pytest
from run_helpers import debug_run


@pytest.fixture(scope="session")
def cheetah_runs(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """Debug-preset runs of the symbolic wind task, one per method, in FOLDER/cheetah-METHOD,
    made once for the session: tests read them and must not change them."""
    runs = tmp_path_factory.mktemp("cheetah_runs")
    for method in ("fans", "oracle", "sac"):
        debug_run(runs, method)
    return runs
