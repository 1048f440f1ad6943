"""Pictures of a recording taken in the real Rerun viewer, headless (papers, READMEs, CI artefacts).

The recipe, as it works on the 2-core development machine: run the native viewer binary that
ships inside the `rerun_cli` package (the `rerun` on PATH is a Python wrapper whose child
outlives a kill) with `--headless` on a free local port, drive it with
`rerun.experimental.ViewerClient`: poll until the file has loaded, set the time cursor paused,
take the screenshot. It renders on the CPU through
Mesa's Vulkan driver (`mesa-vulkan-drivers`; without Vulkan the viewer panics "Failed to get
render context"). `--screenshot-to` alone fires before the data has loaded, so it is not used.

The viewer runs in its own process group with HOME pointed at a temporary folder (it writes
analytics and config there) and `RUST_LOG=error` (notices would cover the picture); the group is
killed on the way out, whatever happened.
"""

from __future__ import annotations

import contextlib
import os
import signal
import socket
import subprocess
import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from rerun.experimental import ViewerClient, ViewerState

LOAD_TIMEOUT_S = 60.0
WINDOW_SIZE = (1400, 900)


class ViewerError(RuntimeError):
    """The headless viewer did not start, load the recording, or answer."""


class UnknownView(ValueError):
    """`--view NAME` names no view of the recording's blueprint."""


@dataclass(frozen=True)
class Screenshot:
    """What `take_screenshot` wrote, and what the viewer had loaded when it took it."""

    path: Path
    view: str | None
    step: int | None
    view_names: list[str]
    entities: list[str]
    timelines: dict[str, tuple[int | None, int | None]]


def rerun_binary() -> Path:
    """The native viewer inside site-packages (`rerun_cli/rerun`), not the Python wrapper."""
    import rerun_cli

    path = Path(rerun_cli.__file__).parent / ("rerun.exe" if os.name == "nt" else "rerun")
    if not path.exists():
        raise ViewerError(f"the rerun viewer binary is missing at {path}; reinstall rerun-sdk")
    return path


def free_port() -> int:
    """A TCP port nobody listens on right now (the OS picks it)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as probe:
        probe.bind(("127.0.0.1", 0))
        return int(probe.getsockname()[1])


def _loaded(state: ViewerState) -> bool:
    """A recording with timelines is open, nothing is still loading, and a blueprint is shown."""
    recordings = [r for r in state.recordings if r.store_id.startswith("Recording")]
    return bool(recordings) and all(r.timelines for r in recordings) and not state.loading \
        and bool(state.views)


@contextlib.contextmanager
def headless_viewer(rrd: Path | Sequence[Path], window_size: tuple[int, int] = WINDOW_SIZE,
                    timeout: float = LOAD_TIMEOUT_S) -> Iterator[ViewerClient]:
    """A headless viewer showing `rrd` (one file, or the parts of one recording), connected and
    loaded; its process group dies on exit."""
    files = [rrd] if isinstance(rrd, Path) else list(rrd)
    port = free_port()
    with tempfile.TemporaryDirectory(prefix="pixel_fans_viewer_") as home:
        env = {**os.environ, "HOME": home, "XDG_CONFIG_HOME": f"{home}/.config",
               "XDG_DATA_HOME": f"{home}/.local/share", "XDG_CACHE_HOME": f"{home}/.cache",
               "RUST_LOG": "error"}
        command = [str(rerun_binary()), "--headless", "--bind", "127.0.0.1", "--port", str(port),
                   "--window-size", f"{window_size[0]}x{window_size[1]}",
                   "--hide-welcome-screen", *(str(Path(path).resolve()) for path in files)]
        log_path = Path(home) / "viewer.log"
        with log_path.open("wb") as log:
            process = subprocess.Popen(command, env=env, stdout=log, stderr=subprocess.STDOUT,
                                       stdin=subprocess.DEVNULL, start_new_session=True)
        try:
            yield _wait_until_loaded(process, port, log_path, timeout)
        finally:
            _kill_group(process)


def _wait_until_loaded(process: subprocess.Popen[bytes], port: int, log_path: Path,
                       timeout: float) -> ViewerClient:
    deadline = time.monotonic() + timeout
    client: ViewerClient | None = None
    last_error = "no answer yet"
    while time.monotonic() < deadline:
        if process.poll() is not None:
            tail = log_path.read_text(errors="replace")[-2000:]
            raise ViewerError(f"the headless viewer exited with {process.returncode}: {tail}"
                              " (it needs a Vulkan driver: apt-get install mesa-vulkan-drivers)")
        try:
            client = client or ViewerClient.connect(f"rerun+http://127.0.0.1:{port}/proxy")
            if _loaded(client.get_state()):
                return client
        except (RuntimeError, OSError) as error:  # not listening yet (ConnectionError), or busy
            last_error = str(error)
        time.sleep(0.25)
    raise ViewerError(f"the headless viewer did not load the recording in {timeout:.0f} s "
                      f"({last_error})")


def _kill_group(process: subprocess.Popen[bytes]) -> None:
    """SIGTERM the viewer's process group, SIGKILL it after 5 s, and reap the process."""
    for sig, wait in ((signal.SIGTERM, 5.0), (signal.SIGKILL, 5.0)):
        try:
            os.killpg(process.pid, sig)
        except ProcessLookupError:
            break
        try:
            process.wait(timeout=wait)
            break
        except subprocess.TimeoutExpired:
            continue
    with contextlib.suppress(subprocess.TimeoutExpired):
        process.wait(timeout=1.0)


def _focus(client: ViewerClient, store_id: str, name: str | None) -> str | None:
    """Hide the top bar; maximise view `name`, or make container `name` the whole layout.

    Returns the view id to capture (None: the whole viewer). A maximised view is captured at the
    window's size instead of the size of its cell in the layout.
    """
    blueprint = client.get_blueprint(store_id=store_id).blueprint
    blueprint["/top_panel"] = {"PanelBlueprint": {"state": "Hidden"}}
    named: dict[str, tuple[str, str]] = {}
    for key, value in blueprint.items():
        for kind in ("View", "Container"):
            entry = value.get(f"{kind}Blueprint") if key.startswith(f"/{kind.lower()}/") else None
            if entry and entry.get("display_name") and entry["display_name"] not in named:
                named[entry["display_name"]] = (kind, key.rsplit("/", 1)[-1])
    view_id = None
    if name is not None:
        if name not in named:
            raise UnknownView(f"no view named {name!r}; the recording has "
                              f"{', '.join(sorted(named))}")
        kind, uuid = named[name]
        viewport = blueprint["/viewport"]["ViewportBlueprint"]
        if kind == "View":
            viewport["maximized"] = view_id = uuid
        else:
            viewport["root_container"] = uuid
            blueprint = _reachable(blueprint, uuid)
    client.set_blueprint(blueprint, store_id=store_id)
    return view_id


def _reachable(blueprint: dict[str, Any], root: str) -> dict[str, Any]:
    """The blueprint without the containers and views that container `root` does not hold."""
    keep, todo = set(), [f"container/{root}"]
    while todo:
        item = todo.pop()
        keep.add(item)
        todo += blueprint.get(f"/{item}", {}).get("ContainerBlueprint", {}).get("contents", [])
    return {key: value for key, value in blueprint.items()
            if not key.startswith(("/container/", "/view/"))
            or "/".join(key.split("/")[1:3]) in keep}


def _stable_png(client: ViewerClient, view_id: str | None, attempts: int = 10) -> bytes:
    """Capture until two pictures in a row are equal.

    The first paint can be empty, and images (decoded asynchronously) and the graph layout
    settle over the next few frames: measured here, 2 to 5 captures of about 0.6 s each.
    """
    previous = b""
    for _ in range(attempts):
        try:
            png = client.take_screenshot(view_id)
        except (RuntimeError, OSError):  # the view has not been painted yet (NotFound)
            time.sleep(0.5)
            continue
        if png and png == previous:
            return png
        previous = png
    if not previous:
        raise ViewerError("the viewer returned no screenshot")
    return previous


def take_screenshot(rrd: Path | Sequence[Path], out: Path, *, view: str | None = None,
                    step: int | None = None, timeline: str = "step",
                    window_size: tuple[int, int] = WINDOW_SIZE,
                    timeout: float = LOAD_TIMEOUT_S) -> Screenshot:
    """Render `rrd` (one file, or the parts of one recording) in the headless viewer and write a
    PNG to `out`.

    view: a view or container name of the blueprint (`blueprint.view_names()`,
    `blueprint.container_names()`); None: the whole viewer. step: where to put the time cursor
    on `timeline`; None: its last time. Raises UnknownView (listing the names) or ViewerError.
    """
    with headless_viewer(rrd, window_size, timeout) as client:
        state = client.get_state()
        recording = next(r for r in state.recordings if r.store_id.startswith("Recording"))
        view_id = _focus(client, recording.store_id, view)
        ranges = {t.name: (t.start, t.end) for t in recording.timelines}
        if timeline in ranges:
            at = step if step is not None else ranges[timeline][1]
            if at is not None:
                client.set_time(timeline, sequence=int(at), play_state="paused")
            step = at
        schema = client.get_recording_schema(recording.store_id, paths_only=True)
        png = _stable_png(client, view_id)
        out = Path(out)
        out.parent.mkdir(parents=True, exist_ok=True)
        out.write_bytes(png)
        return Screenshot(out, view, step, [v.name for v in state.views],
                          [e.entity_path for e in schema.entities], ranges)
