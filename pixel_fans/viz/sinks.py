"""Where a recording goes (a .rrd file, a spawned viewer, a running viewer) without ever stalling.

Training must never fail or stall because no viewer is there. Measured with rerun-sdk 0.41: its
gRPC sink blocks `set_sinks` for 5 s and `disconnect` for another 5 s when nobody listens, and a
viewer spawned without a display dies after about 6 s. So the decisions are made here, first:
without a display nothing is spawned, and a gRPC sink is only added after a TCP probe of the
address succeeded. Each failure becomes one warning and the stream goes on with the sinks that
work. A viewer that goes away later costs nothing: the file sink keeps every row.
"""

from __future__ import annotations

import os
import socket
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import rerun as rr
import rerun.blueprint as rrb

SPAWN_PORT = 9876
PROBE_TIMEOUT_S = 1.0


def has_display() -> bool:
    """Whether a GUI viewer could open a window (on Linux/BSD: DISPLAY or WAYLAND_DISPLAY set)."""
    if sys.platform.startswith(("linux", "freebsd", "openbsd")):
        return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))
    return True


def viewer_url(address: str) -> tuple[str, str, int]:
    """`(url, host, port)` of `PORT`, `HOST:PORT` or `rerun[+http|+https]://HOST:PORT/proxy`."""
    if address.isdigit():
        address = f"127.0.0.1:{address}"
    if "://" not in address:
        address = f"rerun+http://{address}/proxy"
    parts = urlsplit(address)
    if not parts.scheme.startswith("rerun") or not parts.hostname:
        raise ValueError(
            f"cannot read a viewer address from {address!r}: give PORT, HOST:PORT or "
            "rerun+http://HOST:PORT/proxy"
        )
    default_port = 443 if parts.scheme == "rerun+https" else SPAWN_PORT
    return address, parts.hostname, parts.port or default_port


def is_listening(host: str, port: int, timeout: float = PROBE_TIMEOUT_S) -> bool:
    """Whether something accepts TCP connections at host:port (bounded by `timeout`)."""
    try:
        with socket.create_connection((host, port), timeout=timeout):
            return True
    except OSError:
        return False


def spawn_viewer(rec: rr.RecordingStream, save_path: Path | None,
                 warn: Callable[[str], None]) -> str | None:
    """Open a GUI viewer on `SPAWN_PORT` (or reuse one there); its URL, or None after a warning."""
    url = f"rerun+http://127.0.0.1:{SPAWN_PORT}/proxy"
    if not has_display():
        where = (f"saving to {save_path} (open it later with python -m pixel_fans.viz)"
                 if save_path else "and no file to save to")
        warn(f"rerun: --rerun-spawn needs a display (DISPLAY/WAYLAND_DISPLAY unset); "
             f"no viewer opened, {where}")
        return None
    if not is_listening("127.0.0.1", SPAWN_PORT):
        try:
            rec.spawn(port=SPAWN_PORT, connect=False, hide_welcome_screen=True)
        except (RuntimeError, OSError) as error:
            warn(f"rerun: could not spawn a viewer ({error}); recording without it")
            return None
    if is_listening("127.0.0.1", SPAWN_PORT):
        return url
    warn(f"rerun: the spawned viewer does not listen at {url}; recording without it")
    return None


def open_sinks(rec: rr.RecordingStream, *, save_path: Path | None, spawn: bool,
               connect: str | None, blueprint: rrb.Blueprint,
               warn: Callable[[str], None]) -> list[str] | None:
    """Attach the sinks that work to `rec`, the blueprint with them.

    Returns the viewer URLs streamed to, or None when there is nothing at all to record to
    (the caller then records nothing rather than buffering in memory without end).
    """
    urls = []
    if spawn and (url := spawn_viewer(rec, save_path, warn)) is not None:
        urls.append(url)
    if connect is not None:
        url, host, port = viewer_url(connect)
        if is_listening(host, port):
            urls.append(url)
        else:
            warn(f"rerun: no viewer listens at {url}; recording without it")
    sinks: list[Any] = [rr.GrpcSink(url) for url in urls]
    if save_path is not None:
        save_path.parent.mkdir(parents=True, exist_ok=True)
        if not sinks:
            rec.save(save_path, default_blueprint=blueprint)
            return urls
        sinks.insert(0, rr.FileSink(save_path))
    if not sinks:
        warn("rerun: no file and no viewer to record to; nothing is recorded")
        return None
    rec.set_sinks(*sinks, default_blueprint=blueprint)
    return urls
