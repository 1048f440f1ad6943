"""RerunRecorder writes real .rrd files that rerun-sdk's own reader loads, with every entity of
issue 5 on the `step` and `episode` timelines; no viewer there never fails or stalls it."""

from __future__ import annotations

import shutil
import signal
import subprocess
import sys
import textwrap
import time
import warnings
from pathlib import Path

import cv2
import numpy as np
import pytest
from rerun.chunk import RrdReader

from pixel_fans.envs import make_env
from pixel_fans.viz import RerunRecorder, format_summary, summarize
from pixel_fans.viz.__main__ import main as viz_main
from pixel_fans.viz.graph import COLOURS, causal_graph, parse_masks
from pixel_fans.viz.screenshot import free_port
from pixel_fans.viz.sinks import viewer_url

EVERY = 5  # log frames, θ and losses every 5 steps, as the trainer's "every N steps"
EPISODES = 2
LATENTS = [f"z{i}" for i in range(8)]  # pixel mode: the FN-VAE's latent state dims
MASK_SEED = 3


def hand_made_graph(action_dim: int, theta_r: int) -> dict:
    """A graph.json-shaped dict (rows children, cols parents) with a fixed sparse structure."""
    rng = np.random.default_rng(MASK_SEED)
    actions = [f"a{i}" for i in range(action_dim)]
    theta_r_names = [f"theta_r{i}" for i in range(theta_r)]

    def mask(rows: list[str], cols: list[str], density: float = 0.3) -> dict:
        probs = rng.random((len(rows), len(cols))) * 0.4 + (rng.random((len(rows), len(cols)))
                                                             < density) * 0.6
        return {"rows": rows, "cols": cols, "values": (probs > 0.5).astype(int).tolist(),
                "probs": probs.round(3).tolist()}

    masks = {"s->s": mask(LATENTS, LATENTS), "a->s": mask(LATENTS, actions),
             "theta_s->s": mask(LATENTS, ["theta_s0"]), "s->r": mask(["r"], LATENTS, 0.5),
             "a->r": mask(["r"], actions), "theta_s->theta_s": mask(["theta_s0"], ["theta_s0"], 1),
             "theta_r->theta_r": mask(theta_r_names, theta_r_names, 0.5),
             "s->o": mask(["o"], LATENTS, 0.7)}
    return {"masks": masks, "s_min": LATENTS[:3], "theta_min": ["theta_s0", *theta_r_names]}


def record_sawyer_run(path: Path) -> dict:
    """Two real Sawyer-Peg episodes (32 px) logged as the trainer would; returns what was logged.

    Reconstructions are a blurred copy and predictions the blurred previous frame: the real
    model is not part of this layer.
    """
    env, spec = make_env("sawyer_peg", pixels=True, image_size=32, frame_stack=2, seed=0)
    theta_r = len(spec.theta_r_names)
    recorder = RerunRecorder(save_path=path, recording_name="test sawyer",
                             state_names=spec.state_names, theta_s_names=spec.theta_s_names,
                             theta_r_names=spec.theta_r_names, latent_theta_s=1,
                             latent_theta_r=theta_r, show_positions=True)
    rng = np.random.default_rng(0)
    step, logged, graph = 0, 0, hand_made_graph(spec.action_dim, theta_r)
    previous = None
    for _ in range(EPISODES):
        obs, info = env.reset()
        total, done = 0.0, False
        while not done:
            obs, reward, terminated, truncated, info = env.step(rng.uniform(-1, 1, spec.action_dim))
            done, step, total = terminated or truncated, step + 1, total + float(reward)
            recorder.set_time(step, info["episode"])
            frame = obs[-1]
            blurred = cv2.GaussianBlur(frame, (5, 5), 1.0)
            if step % EVERY == 0:
                recorder.log_frames(frame, blurred, previous)
                recorder.log_theta(np.array([np.sin(step / 20)]), rng.normal(size=theta_r),
                                   info["theta"])
                recorder.log_scalars({"loss/rec_obs": 1 / step, "loss/pred_obs": 2 / step,
                                      "loss/kl": 0.1, "sac/alpha": 0.2, "sac/entropy": -4.0,
                                      "perf/steps_per_s": 100.0})
                recorder.log_positions(info["goal"], info["state"][:3])
                logged += 1
            previous = blurred
        recorder.log_scalars({"train/episode_return": total, "train/success": 0.0,
                              "eval/return": total})
        recorder.log_graph(graph)
    recorder.close()
    env.close()
    return {"steps": step, "rows": logged, "graph": graph, "first": EVERY, "spec": spec}


def column(path: Path, entity: str, name: str) -> list:
    """One component column of an entity's temporal rows, read back with rerun's RrdReader."""
    rows: list = []
    for chunk in RrdReader(path).stream():
        if chunk.entity_path == entity and not chunk.is_static:
            rows += chunk.to_record_batch().column(name).to_pylist()
    return rows


@pytest.fixture(scope="module")
def sawyer_run(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("viz") / "run" / "recording.rrd"
    return path, record_sawyer_run(path)


def test_every_entity_has_its_rows_on_step_and_episode(sawyer_run: tuple[Path, dict]) -> None:
    path, run = sawyer_run
    summary = summarize(path)
    n, last = run["rows"], run["steps"]
    per_episode = {"train/episode_return", "train/success", "eval/return", "masks/heatmaps",
                   "graph", *(f"masks/{k.replace('->', '_to_')}" for k in run["graph"]["masks"])}
    per_n = [f"frames/main/{kind}" for kind in ("observation", "reconstruction", "prediction")]
    per_n += ["theta/s/inferred_0",
              *(f"theta/r/inferred_{i}" for i in range(len(run["spec"].theta_r_names))),
              *(f"theta/r/true_{name}" for name in run["spec"].theta_r_names),
              "loss/rec_obs", "loss/pred_obs", "loss/kl", "sac/alpha", "sac/entropy",
              "perf/steps_per_s", "positions/goal", "positions/end_effector", "positions/path"]
    for entity in per_n:
        found = summary.entity(entity)
        assert found.rows == n, (entity, found)
        assert found.ranges["step"] == (run["first"], last), (entity, found.ranges)
        assert found.ranges["episode"] == (0, EPISODES - 1), (entity, found.ranges)
    for entity in per_episode:
        assert summary.entity(entity).rows == EPISODES, entity
        assert summary.entity(entity).timeline_rows == {"step": 2, "episode": 2, "log_time": 2}
    # the end-effector path restarts with each episode
    strips = column(path, "/positions/path", "LineStrips3D:strips")
    assert [len(s[0]) for s in strips] == [*range(1, n // 2 + 1)] * EPISODES
    assert summary.entity("graph").archetypes == {"GraphNodes", "GraphEdges"}
    assert summary.entity("masks/heatmaps").archetypes == {"EncodedImage"}
    assert summary.entity("masks/s_to_s").archetypes == {"Tensor"}
    assert summary.blueprints == 1, "the default blueprint is stored with the recording"
    assert summary.entity("theta/s/inferred_0").static_rows == 1  # its series name and colour
    text = format_summary(summary)
    assert "/frames/main/observation" in text and f"step {run['first']}..{last}" in text


def test_a_pixel_models_graph_shows_s_min_and_its_parents_and_counts_the_rest() -> None:
    latents = [f"z{i}" for i in range(40)]
    s_to_s = np.eye(40, dtype=int)
    s_to_s[0, 5] = s_to_s[1, 7] = s_to_s[9, 30] = 1  # z5 → z0, z7 → z1 (s^min's parents)
    s_to_r = np.zeros((1, 40), dtype=int)
    s_to_r[0, [0, 1]] = 1

    def mask(rows: list[str], cols: list[str], values: np.ndarray) -> dict:
        return {"rows": rows, "cols": cols, "values": values.tolist(), "probs": values.tolist()}

    graph = {"masks": {"s->s": mask(latents, latents, s_to_s),
                       "a->s": mask(latents, ["a0"], np.ones((40, 1), dtype=int)),
                       "s->r": mask(["r"], latents, s_to_r),
                       "s->o": mask(["o"], latents, np.ones((1, 40), dtype=int))},
             "s_min": ["z0", "z1"], "theta_min": []}
    drawn = causal_graph(parse_masks(graph), graph["s_min"], graph["theta_min"])
    states = [node for node in drawn.node_ids if node.startswith("s:")]
    assert states == ["s:z0", "s:z1", "s:z5", "s:z7", "s:others"]
    assert drawn.labels[drawn.node_ids.index("s:others")] == "36 other states"
    assert ("s:z5", "s:z0") in drawn.edges and ("s:z0", "r:r") in drawn.edges
    assert ("a:a0", "s:others") in drawn.edges and ("s:others", "o:o") in drawn.edges
    assert ("s:others", "s:others") not in drawn.edges
    assert len(drawn.edges) == len(set(drawn.edges))
    whole = causal_graph(parse_masks(graph), graph["s_min"], [], max_states=40)
    assert len([node for node in whole.node_ids if node.startswith("s:")]) == 40


def test_graph_edges_and_highlights_follow_the_masks(sawyer_run: tuple[Path, dict]) -> None:
    path, run = sawyer_run
    ids = column(path, "/graph", "GraphNodes:node_ids")[-1]
    colours = dict(zip(ids, column(path, "/graph", "GraphNodes:colors")[-1], strict=True))
    edges = column(path, "/graph", "GraphEdges:edges")[-1]
    masks = run["graph"]["masks"]
    theta_r = len(masks["theta_r->theta_r"]["rows"])
    expected = sum(int(np.sum(m["values"])) for m in masks.values()) + theta_r  # + θ^r → r
    assert len(edges) == expected
    assert "r:r" in ids and "o:o" in ids

    def rgba(rgb: tuple[int, int, int]) -> int:
        return (rgb[0] << 24) | (rgb[1] << 16) | (rgb[2] << 8) | 0xFF

    for name in LATENTS:
        want = COLOURS["s_min"] if name in run["graph"]["s_min"] else COLOURS["s"]
        assert colours[f"s:{name}"] == rgba(want), name
    assert colours["theta_s:theta_s0"] == rgba(COLOURS["theta_min"])
    assert colours["r:r"] == rgba(COLOURS["r"])


def test_theta_s_truth_goes_beside_inferred_theta_s(tmp_path: Path) -> None:
    env, spec = make_env("half_cheetah_wind_aep", pixels=False, seed=1)
    path = tmp_path / "cheetah.rrd"
    with RerunRecorder(save_path=path, theta_s_names=spec.theta_s_names,
                       theta_r_names=spec.theta_r_names, latent_theta_s=2) as recorder:
        winds = []
        for episode in range(3):
            _, info = env.reset()
            recorder.set_time(episode * spec.episode_length, info["episode"])
            recorder.log_theta(np.zeros(2), np.zeros(0), info["theta"])
            winds.append(info["theta"]["wind"])
        with pytest.raises(ValueError, match="neither theta_s_names"):
            recorder.log_theta(np.zeros(2), np.zeros(0), {"mass": 1.0})
    summary = summarize(path)
    assert summary.entity("theta/s/true_wind").rows == 3
    assert summary.entity("theta/s/inferred_1").rows == 3
    values = [row[0] for row in column(path, "/theta/s/true_wind", "Scalars:scalars")]
    assert values == pytest.approx(winds)


def test_graph_with_an_empty_mask_and_malformed_graphs(tmp_path: Path) -> None:
    graph = hand_made_graph(action_dim=2, theta_r=1)
    graph["masks"]["theta_s->s"] = {"rows": LATENTS, "cols": [], "values": [[]] * 8}
    with RerunRecorder(save_path=tmp_path / "g.rrd") as recorder:
        recorder.set_time(0, 0)
        recorder.log_graph(graph)  # a task without θ^s: that mask is left out, no crash
        with pytest.raises(ValueError, match="'masks'"):
            recorder.log_graph({"s_min": []})
        with pytest.raises(ValueError, match="X->Y"):
            recorder.log_graph({"masks": {"s_s": graph["masks"]["s->s"]}})
    summary = summarize(tmp_path / "g.rrd")
    assert summary.entity("masks/heatmaps").rows == 1 and summary.entity("graph").rows == 1
    assert "/masks/theta_s_to_s" not in summary.entities
    edges = column(tmp_path / "g.rrd", "/graph", "GraphEdges:edges")[0]
    pairs = [(e["first"], e["second"]) for e in edges]
    assert pairs and not [p for p in pairs if p[0].startswith("theta_s:") and p[1][:2] == "s:"]


def test_frames_must_be_single_hwc_uint8(tmp_path: Path) -> None:
    with RerunRecorder(save_path=tmp_path / "x.rrd") as recorder:
        stacked = np.zeros((4, 32, 32, 3), np.uint8)
        with pytest.raises(ValueError, match=r"obs\[-1\]"):
            recorder.log_frames(stacked, None, None)
        with pytest.raises(ValueError, match="uint8"):
            recorder.log_frames(np.zeros((32, 32, 3), np.float32), None, None)


def test_spawn_without_display_warns_once_and_keeps_saving(tmp_path: Path,
                                                           monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    path = tmp_path / "spawn.rrd"
    start = time.monotonic()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        recorder = RerunRecorder(save_path=path, spawn=True)
        for step in range(10):
            recorder.set_time(step, 0)
            recorder.log_scalars({"loss/rec_obs": float(step)})
        recorder.close()
        recorder.close()  # idempotent
    assert time.monotonic() - start < 5.0
    messages = [str(w.message) for w in caught if issubclass(w.category, RuntimeWarning)]
    assert len(messages) == 1 and "display" in messages[0], messages
    assert summarize(path).entity("loss/rec_obs").rows == 10


def test_connect_to_nobody_does_not_block_or_raise(tmp_path: Path) -> None:
    path = tmp_path / "connect.rrd"
    start = time.monotonic()
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        with RerunRecorder(save_path=path, connect=f"127.0.0.1:{free_port()}") as recorder:
            for step in range(10):
                recorder.set_time(step, 0)
                recorder.log_scalars({"sac/alpha": 0.1})
    assert time.monotonic() - start < 5.0  # rerun's own gRPC sink would block 10 s here
    assert len([w for w in caught if "no viewer listens" in str(w.message)]) == 1
    assert summarize(path).entity("sac/alpha").rows == 10


def test_no_sink_at_all_records_nothing(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        recorder = RerunRecorder(save_path=None, spawn=True)
    messages = [str(w.message) for w in caught]
    assert len(messages) == 2 and "nothing is recorded" in messages[1], messages
    assert not recorder.enabled
    recorder.log_scalars({"a": 1.0})  # a no-op, not an unbounded in-memory buffer
    recorder.close()
    assert list(tmp_path.iterdir()) == []


def test_viewer_addresses() -> None:
    assert viewer_url("9877") == ("rerun+http://127.0.0.1:9877/proxy", "127.0.0.1", 9877)
    assert viewer_url("host:1234")[1:] == ("host", 1234)
    assert viewer_url("rerun+https://example.org/proxy")[1:] == ("example.org", 443)
    with pytest.raises(ValueError, match="viewer address"):
        viewer_url("http://host:1/x")


def test_ctrl_c_still_leaves_a_complete_file(tmp_path: Path) -> None:
    path = tmp_path / "interrupted.rrd"
    script = textwrap.dedent(f"""
        import time
        from pathlib import Path
        from pixel_fans.viz import RerunRecorder
        recorder = RerunRecorder(save_path=Path({str(path)!r}))
        step = 0
        while True:
            recorder.set_time(step, 0)
            recorder.log_scalars({{"loss/rec_obs": float(step)}})
            if step == 50:
                print("ready", flush=True)
            step += 1
            time.sleep(0.002)
    """)
    child = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE, text=True)
    try:
        assert child.stdout is not None and child.stdout.readline().strip() == "ready"
        child.send_signal(signal.SIGINT)
        _, stderr = child.communicate(timeout=30)
    finally:
        if child.poll() is None:
            child.kill()
    assert "KeyboardInterrupt" in stderr
    entity = summarize(path).entity("loss/rec_obs")
    assert entity.rows >= 51 and entity.ranges["step"][0] == 0


def test_cli_summary_and_bad_input(sawyer_run: tuple[Path, dict], tmp_path: Path,
                                   capsys: pytest.CaptureFixture[str],
                                   monkeypatch: pytest.MonkeyPatch) -> None:
    path, _ = sawyer_run
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert viz_main([str(path.parent)]) == 1  # opening the viewer needs a display
    assert "no display" in capsys.readouterr().err
    assert viz_main([str(path.parent), "--summary"]) == 0
    out = capsys.readouterr().out
    assert "/graph" in out and "/positions/goal" in out and "a blueprint" in out
    assert viz_main([str(tmp_path), "--summary"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "no recording.rrd" in err[0]
    garbage = tmp_path / "broken.rrd"
    garbage.write_bytes(b"not a recording")
    assert viz_main([str(garbage), "--summary"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_cli_leaves_out_an_empty_or_truncated_last_part_with_a_warning(
        sawyer_run: tuple[Path, dict], tmp_path: Path,
        capsys: pytest.CaptureFixture[str]) -> None:
    """A run stopped by a full disk can leave its last recording part cut short or empty."""
    path, _ = sawyer_run
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    shutil.copy(path, run_dir / "recording.rrd")
    data = path.read_bytes()
    (run_dir / "recording.1.rrd").write_bytes(data[:len(data) // 3])
    (run_dir / "recording.2.rrd").write_bytes(b"")
    assert viz_main([str(run_dir), "--summary"]) == 0
    captured = capsys.readouterr()
    assert "/graph" in captured.out and captured.out.count("recording") >= 1
    warnings = captured.err.strip().splitlines()
    assert len(warnings) == 2 and "recording.1.rrd is left out" in warnings[0]
    assert "recording.2.rrd is left out (it is empty)" in warnings[1]
    (run_dir / "recording.rrd").write_bytes(b"")
    (run_dir / "recording.1.rrd").unlink()
    assert viz_main([str(run_dir), "--summary"]) == 2
    assert "no recording part in" in capsys.readouterr().err
