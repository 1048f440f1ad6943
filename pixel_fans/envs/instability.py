"""MuJoCo's own instability signal, read from `MjData.warning`.

When the integrator blows up (a non-finite or huge acceleration, position or velocity), MuJoCo
prints a warning and resets the state to the model's initial pose itself, so the next state is
finite: without this check such a step would enter replay as a teleport. An env compares the
count before and after a step; a rise means the step was unstable.
"""

from __future__ import annotations

import mujoco

_UNSTABLE = (mujoco.mjtWarning.mjWARN_BADQACC, mujoco.mjtWarning.mjWARN_BADQPOS,
             mujoco.mjtWarning.mjWARN_BADQVEL)


def instability_count(data: mujoco.MjData | None) -> int:
    """How many times MuJoCo has flagged `data` as unstable since its last reset (0 for None)."""
    if data is None:
        return 0
    return sum(int(data.warning[kind].number) for kind in _UNSTABLE)
