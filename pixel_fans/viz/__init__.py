"""The Rerun layer: recordings written during training and replay, and tools to inspect them.

`RerunRecorder` writes frames, reconstructions and predictions, inferred θ against the true
factors, training scalars, the learned masks and causal graph, and Sawyer positions to a .rrd
file and/or a viewer, with a default blueprint (`build_blueprint`). `summarize` reads a .rrd back
without a display; `take_screenshot` renders it in the real viewer, headless; `save_video` writes
evaluation episodes as MP4. `python -m pixel_fans.viz RUN_DIR` is the command line.
"""

from pixel_fans.viz.blueprint import build_blueprint, container_names, view_names
from pixel_fans.viz.recorder import RerunRecorder
from pixel_fans.viz.screenshot import Screenshot, UnknownView, ViewerError, take_screenshot
from pixel_fans.viz.summary import RecordingSummary, format_summary, summarize

__all__ = [
    "RecordingSummary",
    "RerunRecorder",
    "Screenshot",
    "UnknownView",
    "ViewerError",
    "build_blueprint",
    "container_names",
    "format_summary",
    "summarize",
    "take_screenshot",
    "view_names",
]
