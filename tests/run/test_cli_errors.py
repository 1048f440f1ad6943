"""Bad input and a missing GL backend: `python -m pixel_fans.train` prints one line on stderr, exits
2, shows no traceback and writes nothing.

Every case runs through `main()` in this process (what `python -m pixel_fans.train` calls), and
a subset (the task table, env construction, the file system, the GL stack) also as a real
subprocess. Those run concurrently: each costs a Python + torch start-up of about 3 CPU-seconds,
too much to pay for every case.
"""

from __future__ import annotations

import os
import subprocess
import sys
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass
from pathlib import Path

import pytest
import torch

from pixel_fans.run.cli import parse_config
from pixel_fans.run.config import FLAT_NAMES, SWITCHES, leaf_fields
from pixel_fans.train import main

SYMBOLIC = "synthetic_fnmdp"
NO_EGL_VENDOR = {"MUJOCO_GL": "egl", "__EGL_VENDOR_LIBRARY_FILENAMES": "/nonexistent.json"}


@dataclass(frozen=True)
class Case:
    args: tuple[str, ...]
    expected: tuple[str, ...]
    """Substrings the error line must hold."""
    env: tuple[tuple[str, str], ...] = ()


CASES: dict[str, Case] = {
    "unknown_task": Case(("--task", "sawyer_pge"),
                         ("unknown task 'sawyer_pge'", "did you mean sawyer_peg")),
    "image_size": Case(("--task", "sawyer_peg", "--pixels", "--image-size", "4"),
                       ("--image-size 4", "at least 8 px")),
    "frame_stack": Case(("--task", "sawyer_peg", "--pixels", "--frame-stack", "0"),
                        ("--frame-stack must be a positive number, got 0",)),
    "zero_budget": Case(("--task", SYMBOLIC, "--total-steps", "0"),
                        ("--total-steps must be a positive number, got 0",)),
    "negative_budget": Case(("--task", SYMBOLIC, "--total-steps", "-5"),
                            ("--total-steps must be a positive number, got -5",)),
    "gym_id_missing": Case(("--task", "gym:NoSuchEnv-v9"),
                           ("gym:NoSuchEnv-v9", "doesn't exist", "--env-module")),
    "gym_obs_not_box": Case(("--task", "gym:FrozenLake-v1"),
                            ("observation space Discrete(16) is not a flat Box",)),
    "gym_actions_not_box": Case(("--task", "gym:CartPole-v1"),
                                ("action space Discrete(2) is not a Box",)),
    "task_option_unknown": Case(("--task", "half_cheetah_wind_aep", "--task-options", "wnd=2"),
                                ("half_cheetah_wind_aep has no option wnd",
                                 "its options: degree, wind_scale, episode_length")),
    "task_option_not_pair": Case(("--task", SYMBOLIC, "--task-options", "wind_scale"),
                                 ("'wind_scale' is not KEY=VALUE",)),
    "gym_option_unknown": Case(("--task", "gym:Pendulum-v1", "--task-options", "gg=1"),
                               ("unexpected keyword argument 'gg'", "check --task-options")),
    "cuda_without_cuda": Case(("--task", SYMBOLIC, "--device", "cuda"),
                              ("--device cuda, but torch sees no CUDA device",)),
    "resume_no_run": Case(("--resume", "{empty}"), ("no run there", "without --resume")),
    "run_dir_not_writable": Case(("--task", SYMBOLIC, "--run-dir", "{a_file}/sub"),
                                 ("is not writable", "Not a directory", "--run-dir")),
    "mask_warmup": Case(("--task", SYMBOLIC, "--init-updates", "10", "--mask-warmup-updates", "10"),
                        ("--mask-warmup-updates 10 leaves none of the 10 --init-updates",)),
    "critic_grad_clip": Case(("--task", SYMBOLIC, "--critic-grad-clip", "-1"),
                             ("--critic-grad-clip must be >= 0",)),
    "input_clip": Case(("--task", SYMBOLIC, "--input-clip", "-1"), ("--input-clip must be >= 0",)),
    "bad_choice": Case(("--task", SYMBOLIC, "--method", "sacc"),
                       ("argument --method: invalid choice: 'sacc'",)),
    "seed_negative": Case(("--task", SYMBOLIC, "--seed", "-1"),
                          ("--seed -1: give a seed from 0 to 4294967295",)),
    "seed_huge": Case(("--task", SYMBOLIC, "--seed", str(2**70)), ("give a seed from 0 to",)),
    "threads_huge": Case(("--task", SYMBOLIC, "--threads", "100000"),
                         ("--threads 100000: this machine has",)),
    "init_threads_huge": Case(("--task", SYMBOLIC, "--run.init-threads", "100000"),
                              ("--init-threads 100000: this machine has",)),
    "replay_too_big": Case(("--task", SYMBOLIC, "--replay-size", str(10**12)),
                           ("does not fit in memory", "lower --replay-size")),
    "image_too_big": Case(("--task", "half_cheetah_wind_aep", "--pixels", "--image-size",
                           "100000"), ("does not fit in memory", "--image-size")),
    "sequence_longer_than_episode": Case(
        ("--task", "half_cheetah_wind_aep", "--symbolic", "--sequence-length", "51"),
        ("--sequence-length 51 is longer than an episode of half_cheetah_wind_aep (50 steps)",)),
    "task_option_not_finite": Case(
        ("--task", "half_cheetah_wind_aep", "--symbolic", "--task-options", "wind_scale=NaN"),
        ("--task-options wind_scale=nan: not a finite number",)),
    "task_option_wrong_type": Case(
        ("--task", "half_cheetah_wind_aep", "--symbolic", "--task-options", "episode_length=ab"),
        ("episode_length=ab: half_cheetah_wind_aep's episode_length takes an integer",)),
    "unknown_camera": Case(("--task", "half_cheetah_wind_aep", "--pixels", "--camera", "top"),
                           ("camera 'top' is not in the scene; its cameras: track",)),
    "value_not_finite": Case(("--task", SYMBOLIC, "--model.k-kl", "nan"),
                             ("--model.k-kl nan: give a finite number",)),
    "value_out_of_range": Case(("--task", SYMBOLIC, "--sac.gamma", "1.5"),
                               ("--sac.gamma must be in (0, 1], got 1.5",)),
    "config_file_not_json": Case(("--config", "{a_file}"), ("give a run's config.json",)),
    "users_folder": Case(("--task", SYMBOLIC, "--run-dir", "{workdir}"),
                         ("is not empty (a_file, empty)", "holds no pixel_fans run")),
    "name_too_long": Case(("--task", SYMBOLIC, "--run-dir", "{empty}/" + "x" * 300),
                          ("File name too long", "choose another with --run-dir")),
    "mujoco_gl_invalid": Case(("--task", "half_cheetah_wind_aep", "--symbolic"),
                              ("MUJOCO_GL=nonsense is not a MuJoCo GL backend",),
                              (("MUJOCO_GL", "nonsense"),)),
    "pyopengl_disagrees": Case(("--task", "sawyer_peg", "--pixels"),
                               ("MUJOCO_GL=egl but PYOPENGL_PLATFORM=osmesa",),
                               (("MUJOCO_GL", "egl"), ("PYOPENGL_PLATFORM", "osmesa"))),
    "no_gl_backend": Case(("--task", "sawyer_peg", "--pixels"),
                          ("off-screen rendering failed with MUJOCO_GL=egl",
                           "Debian package libegl1", "libosmesa6", "--symbolic"),
                          tuple(NO_EGL_VENDOR.items())),
}


SUBPROCESS_CASES = ("unknown_task", "gym_obs_not_box", "run_dir_not_writable", "no_gl_backend",
                    "mujoco_gl_invalid", "pyopengl_disagrees")


@dataclass
class Outcome:
    returncode: int
    stdout: str
    stderr: str
    workdir: Path


def _prepare(name: str, root: Path) -> tuple[Path, list[str]]:
    """A fresh working folder (holding an empty folder and a plain file) and the case's flags."""
    workdir = root / name
    workdir.mkdir()
    empty, a_file = workdir / "empty", workdir / "a_file"
    empty.mkdir()
    a_file.write_text("not a folder\n")
    args = [arg.format(empty=empty, a_file=a_file, workdir=workdir) for arg in CASES[name].args]
    if "--run-dir" not in args and "--resume" not in args:
        args += ["--run-dir", str(workdir / "run")]
    preset = [] if "--config" in args else ["--preset", "debug"]
    return workdir, [*preset, *args]


def _launch(name: str, root: Path) -> Outcome:
    workdir, args = _prepare(name, root)
    env = {**os.environ, **dict(CASES[name].env)}
    done = subprocess.run([sys.executable, "-m", "pixel_fans.train", *args], cwd=workdir,
                          env=env, capture_output=True, text=True, timeout=180)
    return Outcome(done.returncode, done.stdout, done.stderr, workdir)


def _check(name: str, outcome: Outcome) -> None:
    lines = outcome.stderr.strip().splitlines()
    assert outcome.returncode == 2, outcome.stderr
    assert len(lines) == 1 and "Traceback" not in outcome.stderr, outcome.stderr
    assert lines[0].startswith("pixel_fans.train: error: "), lines[0]
    for part in CASES[name].expected:
        assert part in lines[0], lines[0]
    assert outcome.stdout == ""  # not even the start banner: nothing began
    assert sorted(p.name for p in outcome.workdir.iterdir()) == ["a_file", "empty"]
    assert not any((outcome.workdir / "empty").iterdir())


@pytest.fixture(scope="module")
def subprocess_outcomes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Outcome]:
    root = tmp_path_factory.mktemp("cli_errors")
    with ThreadPoolExecutor(max_workers=3) as pool:
        futures = {name: pool.submit(_launch, name, root) for name in SUBPROCESS_CASES}
        return {name: future.result() for name, future in futures.items()}


@pytest.mark.parametrize("name", SUBPROCESS_CASES)
def test_cli_process_prints_one_line_exits_2_writes_nothing(
        subprocess_outcomes: dict[str, Outcome], name: str) -> None:
    _check(name, subprocess_outcomes[name])


@pytest.mark.parametrize("name", [name for name in CASES if name != "no_gl_backend"])
def test_main_reports_bad_input_as_one_line_and_exit_2(
        tmp_path: Path, capsys: pytest.CaptureFixture[str], monkeypatch: pytest.MonkeyPatch,
        name: str) -> None:
    if name == "cuda_without_cuda" and torch.cuda.is_available():
        pytest.skip("this machine has CUDA")
    workdir, args = _prepare(name, tmp_path)
    monkeypatch.chdir(workdir)  # where a default runs/ folder would appear
    for key, value in CASES[name].env:
        monkeypatch.setenv(key, value)
    try:
        code = main(args)
    except SystemExit as exit_:  # argparse's own errors
        code = exit_.code  # type: ignore[assignment]
    captured = capsys.readouterr()
    _check(name, Outcome(int(code), captured.out, captured.err, workdir))


def test_help_lists_every_config_field_without_double_negations(
        capsys: pytest.CaptureFixture[str]) -> None:
    with pytest.raises(SystemExit) as done:
        main(["--help"])
    assert done.value.code == 0
    text = capsys.readouterr().out
    assert "--no-no-" not in text and ".no-no-" not in text
    for path in leaf_fields():  # every SAC and FN-VAE hyper-parameter among them
        assert "--" + path.replace("_", "-") in text, path
    for name in [*FLAT_NAMES, *SWITCHES]:  # the flat config's flags, as aliases
        assert "--" + name.replace("_", "-") in text, name
    config = parse_config(["--no-masks", "--no-rerun"])
    assert not config.model.learn_masks and not config.run.rerun
    assert parse_config([]).model.learn_masks
