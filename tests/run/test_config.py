"""The sectioned config: every value in config.json and under its flag, the flat flags as
aliases, flat config files of earlier runs read as they were trained, and `--config FILE`."""

from __future__ import annotations

import dataclasses
import json
from dataclasses import replace
from pathlib import Path

import pytest
from run_helpers import metrics

from pixel_fans.agent.sac import SACConfig
from pixel_fans.model import FNVAEConfig
from pixel_fans.model.config import PAPER_VALUES
from pixel_fans.run.cli import parse_config
from pixel_fans.run.config import (
    BUNDLES,
    FLAT_NAMES,
    NOT_HASHED,
    SWITCHES,
    SYMBOLIC_DEFAULTS,
    TASK_DEFAULTS,
    WARMUP_SHARE,
    TrainConfig,
    config_hash,
    get_path,
    leaf_fields,
    preset_config,
    with_values,
)
from pixel_fans.train import main


def _leaves(values: dict, prefix: str = "") -> set[str]:
    found: set[str] = set()
    for key, value in values.items():
        path = f"{prefix}{key}"
        found |= _leaves(value, f"{path}.") if isinstance(value, dict) else {path}
    return found


def test_config_json_holds_every_value_and_config_of_it_repeats_the_run(
        cheetah_runs: Path, tmp_path: Path) -> None:
    saved = cheetah_runs / "cheetah-fans" / "config.json"
    values = json.loads(saved.read_text())
    assert _leaves(values) == set(leaf_fields())
    assert {f"model.{f.name}" for f in dataclasses.fields(FNVAEConfig)} <= _leaves(values)
    again = tmp_path / "again"
    assert main(["--config", str(saved), "--run-dir", str(again)]) == 0
    assert metrics(again) == metrics(cheetah_runs / "cheetah-fans")
    repeated = TrainConfig.from_json((again / "config.json").read_text())
    assert repeated == with_values(TrainConfig.from_json(saved.read_text()),
                                   {"run.run_dir": str(again)})


def test_a_flag_beside_config_wins_and_run_dir_is_not_carried_over(cheetah_runs: Path) -> None:
    saved = str(cheetah_runs / "cheetah-fans" / "config.json")
    config = parse_config(["--config", saved, "--model.k-kl", "0.05", "--seed", "3"])
    original = TrainConfig.from_json(Path(saved).read_text())
    assert (config.model.k_kl, config.run.seed) == (0.05, 3)
    assert config.run.run_dir is None and config.run.resume is None
    assert with_values(config, {"model.k_kl": original.model.k_kl, "seed": 0,
                                "run_dir": original.run.run_dir}) == original


@pytest.mark.parametrize(("flat", "nested", "value"), [
    ("--sac-batch", "--sac.batch-size", "7"),
    ("--sparsity-weight", "--model.k-sparse", "0.5"),
    ("--mask-warmup-updates", "--model.mask-warmup-steps", "10"),
    ("--total-steps", "--run.total-steps", "99"),
    ("--task", "--env.task", "half_cheetah_wind_aep"),
    ("--input-clip", "--policy.input-clip", "5"),
])
def test_flat_flags_are_aliases_of_their_paths(flat: str, nested: str, value: str) -> None:
    assert parse_config([flat, value]) == parse_config([nested, value])


def test_switches_and_booleans_set_their_paths() -> None:
    for name, (path, value) in SWITCHES.items():
        assert get_path(parse_config(["--" + name.replace("_", "-")]), path) == value, name
    assert parse_config(["--symbolic"]).env.pixels is False
    assert parse_config(["--no-pixels"]) == parse_config(["--env.no-pixels"])
    assert parse_config(["--model.no-learn-masks"]).model.learn_masks is False
    assert parse_config(["--mixed-theta"]).model.mixed_theta_encoder is True
    assert parse_config(["--model.cnn-filters", "8", "8", "16", "16", "32"]).model.cnn_filters \
        == (8, 8, 16, 16, 32)


def test_the_mask_warmup_and_anneal_follow_the_initialisation_unless_given() -> None:
    cpu = preset_config("cpu")
    assert cpu.model.mask_warmup_steps == round(WARMUP_SHARE * cpu.run.init_updates) > 0
    assert cpu.model.mask_anneal_steps == cpu.run.init_updates - cpu.model.mask_warmup_steps
    followed = parse_config(["--init-updates", "900"]).model
    assert (followed.mask_warmup_steps, followed.mask_anneal_steps) == (400, 500)
    assert parse_config(["--init-updates", "50", "--mask-warmup-updates", "10"]) \
        .model.mask_anneal_steps == 40
    given = parse_config(["--init-updates", "50", "--model.mask-anneal-steps", "7"]).model
    assert (given.mask_warmup_steps, given.mask_anneal_steps) == (22, 7)
    # a warm-up of 0 (the paper's) stays off when the initialisation changes
    off = with_values(parse_config(["--mask-warmup-updates", "0"]), {"init_updates": 90})
    assert (off.model.mask_warmup_steps, off.model.mask_anneal_steps) == (0, 90)


def test_a_symbolic_run_takes_the_presets_symbolic_initialisation() -> None:
    symbolic = SYMBOLIC_DEFAULTS["cpu"]["run.init_updates"]
    pixels = preset_config("cpu").run.init_updates  # sawyer_peg, the default task, on pixels
    assert symbolic > pixels
    assert preset_config("cpu", "half_cheetah_wind_aep").run.init_updates == symbolic
    assert parse_config(["--task", "half_cheetah_wind_aep"]).run.init_updates == symbolic
    assert parse_config(["--symbolic"]).run.init_updates == symbolic
    assert parse_config(["--task", "gym:Pendulum-v1"]).run.init_updates == symbolic
    back = parse_config(["--task", "half_cheetah_wind_aep", "--pixels"])
    assert back.run.init_updates == pixels
    assert back.model.mask_warmup_steps == round(WARMUP_SHARE * pixels)
    assert parse_config(["--symbolic", "--init-updates", "40"]).run.init_updates == 40
    run, pixel_run = parse_config(["--symbolic"]).run, back.run
    assert (run.init_episodes, run.model_batch) == (
        SYMBOLIC_DEFAULTS["cpu"]["run.init_episodes"], SYMBOLIC_DEFAULTS["cpu"]["run.model_batch"])
    assert (pixel_run.init_episodes, pixel_run.model_batch) == (20, 16)  # sized for pixels
    assert parse_config(["--preset", "paper", "--symbolic"]).run.init_updates == \
        preset_config("paper").run.init_updates  # a preset without symbolic values


def test_paper_model_puts_back_the_appendix_values_and_flags_beside_it_win() -> None:
    default = parse_config(["--task", "half_cheetah_wind_aep"]).model
    paper = parse_config(["--task", "half_cheetah_wind_aep", "--paper-model"]).model
    for name, value in PAPER_VALUES.items():
        assert getattr(paper, name) == value != getattr(default, name), name
    assert paper.mask_anneal_steps == SYMBOLIC_DEFAULTS["cpu"]["run.init_updates"]
    mixed = parse_config(["--paper-model", "--model.k-kl", "0.2"]).model
    assert (mixed.k_kl, mixed.k_sparse) == (0.2, PAPER_VALUES["k_sparse"])
    assert paper == replace(default, **PAPER_VALUES, mask_anneal_steps=paper.mask_anneal_steps)


def test_a_saved_model_section_without_the_recipes_fields_reads_as_trained() -> None:
    saved = json.loads(preset_config("cpu", "half_cheetah_wind_aep").to_json())
    del saved["model"]["reward_mask_gradient"]  # saved when one gradient trained every mask
    del saved["model"]["k_kl_theta_s"]  # and one KL weight every θ, in both phases
    del saved["model"]["k_kl_policy"]
    model = TrainConfig.from_json(json.dumps(saved)).model
    assert model.reward_mask_gradient == model.mask_gradient == "leave_one_out"
    assert model.k_kl_theta_s == model.k_kl_policy == model.k_kl == 0.05
    for name in ("segment_mates", "mask_gradient"):
        del saved["model"][name]
    model = TrainConfig.from_json(json.dumps(saved)).model
    assert (model.segment_mates, model.mask_gradient, model.reward_mask_gradient) == (
        0, "straight_through", "straight_through")


def test_a_tasks_defaults_sit_between_the_preset_and_the_flags(tmp_path: Path) -> None:
    peg = TASK_DEFAULTS["sawyer_peg"]["sac.init_alpha"]
    assert peg != SACConfig().init_alpha
    assert parse_config([]).sac.init_alpha == peg  # sawyer_peg is the default task
    assert parse_config(["--env.task", "sawyer_peg"]).sac.init_alpha == peg
    assert parse_config(["--task", "half_cheetah_wind_aep"]).sac.init_alpha == 1.0
    assert parse_config(["--task", "sawyer_peg", "--sac.init-alpha", "0.5"]).sac.init_alpha == 0.5
    assert preset_config("debug").sac.init_alpha == peg
    assert preset_config("debug", "sawyer_reach").sac.init_alpha == 1.0
    # they follow the task wherever it changes, unless given
    reach = with_values(preset_config("debug"), {"task": "sawyer_reach"})
    assert reach.sac.init_alpha == 1.0 and reach.sac.batch_size == 32  # the preset's other values
    assert with_values(reach, {"task": "sawyer_peg"}).sac.init_alpha == peg
    given = with_values(reach, {"task": "sawyer_peg", "sac.init_alpha": 0.3})
    assert given.sac.init_alpha == 0.3
    assert with_values(given, {"task": "sawyer_peg"}).sac.init_alpha == 0.3  # no change: kept
    # config.json holds it: a --config of a peg run keeps it, unless it names another task
    (tmp_path / "config.json").write_text(given.to_json())
    assert parse_config(["--config", str(tmp_path / "config.json")]).sac.init_alpha == 0.3
    again = parse_config(["--config", str(tmp_path / "config.json"), "--task", "sawyer_reach"])
    assert again.sac.init_alpha == 1.0 and again.env.task == "sawyer_reach"


def test_a_flat_config_file_reads_as_it_was_trained() -> None:
    """config.json as runs wrote it before the sections: the flat names, the model from the
    preset's base (tiny for debug) with the model values of that time (`PAPER_VALUES`) and the
    flat values and ablation switches over it."""
    flat = {"task": "half_cheetah_wind_aep", "pixels": False, "method": "fans",
            "preset": "debug", "seed": 2, "total_steps": 120, "init_updates": 3,
            "latent_dim": 8, "theta_s_dim": 4, "theta_r_dim": 4, "sparsity_weight": 1.0,
            "mask_warmup_updates": 1, "no_smoothness": True, "no_masks": False,
            "no_sparsity": False, "no_compact": True, "no_rerun": True, "sac_batch": 32,
            "critic_grad_clip": 10.0, "input_clip": 10.0, "mixed_theta": False,
            "run_dir": "runs/old", "gone_field": 1}
    config = TrainConfig.from_json(json.dumps(flat))
    assert config.model == replace(FNVAEConfig.tiny(latent_dim=8).paper(), k_sparse=1.0,
                                   k_smooth=0.0, mask_warmup_steps=1, mask_anneal_steps=2)
    assert (config.sac.batch_size, config.sac.critic_grad_clip) == (32, 10.0)
    assert (config.policy.compact, config.run.rerun, config.run.seed) == (False, False, 2)
    assert config.env.task == "half_cheetah_wind_aep" and config.run.run_dir == "runs/old"
    del flat["input_clip"]  # saved before the clip existed: trained without it
    assert TrainConfig.from_json(json.dumps(flat)).policy.input_clip == 0.0
    flat["mask_gradient"] = "contrast"  # one gradient for every mask then
    model = TrainConfig.from_json(json.dumps(flat)).model
    assert model.mask_gradient == model.reward_mask_gradient == "contrast"


def test_every_flat_name_and_switch_reaches_a_path() -> None:
    for name, path in FLAT_NAMES.items():
        assert path in leaf_fields(), name
    for name, (path, _) in SWITCHES.items():
        assert path in leaf_fields(), name
    for name, paths in BUNDLES.items():
        assert set(paths) <= set(leaf_fields()), name


@pytest.mark.parametrize(("argv", "expected"), [
    (["--config", "missing.json"], "--config missing.json: "),
    (["--config", "bad.json"], "give a run's config.json"),
    (["--preset", "debug", "--config", "x.json"], "drop one of them"),
    (["--model.theta-s-dim", "0"], "theta sizes must be >= 1"),
    (["--model.smoothness", "wavy"], "invalid choice: 'wavy'"),
    (["--sac.gamma", "1.5", "--task", "synthetic_fnmdp"], "--sac.gamma must be in (0, 1]"),
    (["--model.learning-rate", "0", "--task", "synthetic_fnmdp"],
     "--model.learning-rate must be a positive number"),
    (["--model.k-kl", "-1", "--task", "synthetic_fnmdp"], "--model.k-kl must be >= 0"),
])
def test_bad_config_values_are_one_line_errors(argv: list[str], expected: str, tmp_path: Path,
                                               capsys: pytest.CaptureFixture[str],
                                               monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    (tmp_path / "bad.json").write_text('{"run": [1, 2')
    try:
        code = main([*argv, "--run-dir", str(tmp_path / "run")])
    except SystemExit as exit_:  # argparse's own errors
        code = int(exit_.code)  # type: ignore[arg-type]
    err = capsys.readouterr().err
    assert code == 2 and expected in err and len(err.strip().splitlines()) == 1, err
    assert not (tmp_path / "run").exists()


def test_resume_refuses_config(cheetah_runs: Path, capsys: pytest.CaptureFixture[str]) -> None:
    run_dir = cheetah_runs / "cheetah-fans"
    code = main(["--resume", str(run_dir), "--config", str(run_dir / "config.json")])
    assert code == 2 and "--config" in capsys.readouterr().err


def test_what_a_resume_may_change_leaves_the_config_digest_alone() -> None:
    from pixel_fans.run.setup import RESUME_OVERRIDES

    assert set(RESUME_OVERRIDES) <= set(NOT_HASHED)
    config = preset_config("debug")
    changed = with_values(config, {"total_steps": 999, "threads": 2, "run_dir": "elsewhere"})
    assert config_hash(changed) == config_hash(config)
    assert config_hash(with_values(config, {"seed": 1})) != config_hash(config)
