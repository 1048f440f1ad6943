"""`python -m pixel_fans.viz RUN_DIR`: open, summarise or photograph a run's Rerun recording,
or replay its checkpoint into a new one.

    python -m pixel_fans.viz runs/x                     # open runs/x's recording in the viewer
    python -m pixel_fans.viz runs/x --summary           # entities, rows, time ranges (no display)
    python -m pixel_fans.viz runs/x --screenshot a.png [--view graph] [--step 500] [--size 1400x900]
    python -m pixel_fans.viz --replay runs/x [--episodes 3] [--out runs/x/replay.rrd]

A run directory's recording is recording.rrd and, after a resume, recording.1.rrd, ... under one
recording id: all parts are opened, summarised and photographed together. RUN_DIR may also be a
.rrd path, taken alone (not with --replay, which needs the run's config and checkpoints;
--summary and --screenshot then apply to the replay's recording). Bad input (no recording, unknown
view, no run to replay) prints one line on stderr and exits with 2; a viewer that cannot start
exits with 1.
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import warnings
from collections.abc import Sequence
from pathlib import Path

from pixel_fans.viz.recording_files import recording_parts

RECORDING_NAME = "recording.rrd"


class BadInput(ValueError):
    """What the user passed cannot be used (the message says why); exit status 2."""


def build_parser() -> argparse.ArgumentParser:
    """The CLI's arguments (a function so that other modes can be added beside these)."""
    parser = argparse.ArgumentParser(
        prog="python -m pixel_fans.viz", description=__doc__.split("\n")[0],
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("run", type=Path, help=f"run directory (holding {RECORDING_NAME}) or .rrd")
    parser.add_argument("--summary", action="store_true",
                        help="print the entities with row counts and time ranges, no display")
    parser.add_argument("--screenshot", type=Path, metavar="OUT.png",
                        help="render in the real Rerun viewer, headless, and save a PNG")
    parser.add_argument("--view", metavar="NAME",
                        help="with --screenshot: one view (e.g. graph, masks, theta_s) or row "
                             "(frames, theta, training, structure); default the whole viewer")
    parser.add_argument("--step", type=int, metavar="N",
                        help="with --screenshot: time cursor on the step timeline (default last)")
    parser.add_argument("--size", default="1400x900", metavar="WxH",
                        help="with --screenshot: viewer window size in pixels")
    parser.add_argument("--replay", action="store_true",
                        help="roll the run's newest checkpoint out with the deterministic policy "
                             "and record frames, reconstructions, predictions and θ")
    parser.add_argument("--episodes", type=int, metavar="N",
                        help="with --replay: episodes to roll out (default 3)")
    parser.add_argument("--out", type=Path, metavar="PATH",
                        help="with --replay: the .rrd to write (default RUN_DIR/replay.rrd)")
    return parser


def find_recordings(run: Path) -> list[Path]:
    """`[run]` when it is a .rrd file, else the parts of `run/recording.rrd`; BadInput when
    missing."""
    if run.is_file():
        if run.suffix != ".rrd":
            raise BadInput(f"{run} is not a .rrd file")
        return [run]
    if run.is_dir():
        candidate = run / RECORDING_NAME
        if candidate.is_file():
            readable = [part for part in recording_parts(candidate) if _readable(part)]
            if not readable:
                raise BadInput(f"no recording part in {run} can be read (see the warnings)")
            return readable
        raise BadInput(f"no {RECORDING_NAME} in {run} (was the run made with --no-rerun, or saved "
                       "elsewhere with --rerun-save? pass the .rrd path)")
    raise BadInput(f"{run} does not exist")


def _readable(part: Path) -> bool:
    """Whether a run's recording part can be read; a warning where not (a run stopped by a full
    disk leaves an empty or truncated last part: the others still show the run)."""
    from rerun.chunk import RrdReader

    reason = "it is empty" if part.stat().st_size == 0 else None
    if reason is None:
        try:
            with warnings.catch_warnings():  # rerun's note that a cut file has no footer
                warnings.simplefilter("ignore")
                RrdReader(part).recordings()
        except RuntimeError as error:
            reason = " ".join(str(error).split())[:200]
    if reason is not None:
        print(f"pixel_fans.viz: warning: {part} is left out ({reason})", file=sys.stderr)
    return reason is None


def _window_size(text: str) -> tuple[int, int]:
    try:
        width, height = (int(part) for part in text.lower().split("x"))
    except ValueError:
        raise BadInput(f"--size wants WxH in pixels, e.g. 1400x900, got {text!r}") from None
    if width < 100 or height < 100:
        raise BadInput(f"--size {text} is too small (at least 100x100)")
    return width, height


def _open_in_viewer(rrds: list[Path]) -> int:
    from pixel_fans.viz.screenshot import rerun_binary
    from pixel_fans.viz.sinks import has_display

    if not has_display():
        print(f"pixel_fans.viz: no display to open {rrds[0]}; use --summary or --screenshot "
              "OUT.png", file=sys.stderr)
        return 1
    try:
        return subprocess.call([str(rerun_binary()), *map(str, rrds)])
    except KeyboardInterrupt:
        return 130


def _replay(args: argparse.Namespace) -> Path:
    """Run `--replay`; the recording it wrote. Bad run directories become BadInput."""
    from pixel_fans.run.checkpoint import NoCheckpoint
    from pixel_fans.run.restore import RunDirError
    from pixel_fans.run.setup import UsageError
    from pixel_fans.viz.replay import DEFAULT_EPISODES, replay

    if not args.run.is_dir():
        raise BadInput(f"--replay wants a run directory, {args.run} is none")
    try:
        result = replay(args.run, episodes=args.episodes or DEFAULT_EPISODES, out=args.out)
    except (RunDirError, NoCheckpoint, UsageError) as error:  # ReplayError is a RunDirError
        raise BadInput(str(error)) from error
    shown = ", ".join(f"{value:.3g}" for value in result.returns)
    success = "" if result.successes is None else f", success {sum(result.successes)}/" \
        f"{len(result.successes)}"
    print(f"wrote {result.path} ({len(result.returns)} episodes from {result.checkpoint.name}, "
          f"{result.logged} steps recorded; returns {shown}{success})")
    return result.path


def main(argv: Sequence[str] | None = None) -> int:
    """Run the CLI; returns the exit status."""
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.screenshot is None and (args.view is not None or args.step is not None):
        parser.error("--view and --step go with --screenshot")
    if not args.replay and (args.episodes is not None or args.out is not None):
        parser.error("--episodes and --out go with --replay")
    from pixel_fans.viz.screenshot import UnknownView, ViewerError, take_screenshot
    from pixel_fans.viz.summary import format_summary, summarize

    try:
        rrds = [_replay(args)] if args.replay else find_recordings(args.run)
        if args.summary:
            print("\n".join(format_summary(summarize(rrd)) for rrd in rrds))
        if args.screenshot is not None:
            shot = take_screenshot(rrds, args.screenshot, view=args.view, step=args.step,
                                   window_size=_window_size(args.size))
            where = f"view {shot.view}" if shot.view else "whole viewer"
            print(f"wrote {shot.path} ({where}, step {shot.step}, "
                  f"{len(shot.entities)} entities loaded)")
        if not args.summary and args.screenshot is None and not args.replay:
            return _open_in_viewer(rrds)
    except (BadInput, UnknownView) as error:
        print(f"pixel_fans.viz: {error}", file=sys.stderr)
        return 2
    except ViewerError as error:
        print(f"pixel_fans.viz: {error}", file=sys.stderr)
        return 1
    except (ValueError, OSError) as error:  # an unreadable or truncated .rrd
        print(f"pixel_fans.viz: cannot read {args.run}: {error}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    sys.exit(main())
