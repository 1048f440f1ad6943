"""pixel_fans: FANS-RL (Factored Adaptation for Non-Stationary RL), centred on raw pixels.

`pixel_fans.load(RUN_DIR)` returns a trained run's agent with its env spec and config
(`pixel_fans.run.restore.LoadedRun`).
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from pixel_fans.run.restore import LoadedRun

__version__ = "0.1.0"


def load(run_dir: Path | str, device: str = "auto") -> LoadedRun:
    """The agent of a run directory, from its newest checkpoint (`pixel_fans.run.restore`).

    Imported on call: `import pixel_fans.envs` must not pull in torch and the whole run layer.
    """
    from pixel_fans.run.restore import load as load_run

    return load_run(run_dir, device)
