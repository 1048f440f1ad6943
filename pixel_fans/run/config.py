"""Training configuration: one frozen dataclass, named presets, and the resolved-config file.

Presets give the defaults that depend on the budget; a flag given on the command line wins over
its preset. `paper` follows the appendix (Tables A4-A6 for model initialisation, D.4 for sizes);
`cpu` is the default without CUDA, sized to finish within an hour on 2 cores (the Sawyer-Peg
pixel run took 25 min there); `debug` is tiny and is what the tests run.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any, Literal

from pixel_fans.agent import AgentConfig, SACConfig
from pixel_fans.model import FNVAEConfig

Method = Literal["fans", "sac", "oracle"]
Device = Literal["auto", "cpu", "cuda"]
Preset = Literal["debug", "cpu", "paper"]
Smoothness = Literal["plain", "ma", "ema"]
MaskGradient = Literal["straight_through", "contrast", "relaxed"]
CriticTheta = Literal["acting", "held"]


@dataclass(frozen=True)
class TrainConfig:
    """Everything a training run reads; written to RUN_DIR/config.json."""

    task: str = "sawyer_peg"
    """Task name (`python -m pixel_fans.envs` lists them) or gym:ID for any gymnasium Box env."""
    pixels: bool | None = None
    """Observe stacked frames (--pixels) or the symbolic state (--no-pixels / --symbolic); default:
    the task's mode in the paper (pixels for sawyer_peg)."""
    image_size: int = 64
    """Square frame size in pixels."""
    frame_stack: int = 4
    """Frames stacked in one observation (k)."""
    camera: str | None = None
    """Camera name (default: the task's own)."""
    env_module: str | None = None
    """Module imported before building a gym:ID task, so it can register the id."""
    task_options: str | None = None
    """Task constructor options, KEY=VALUE[,KEY=VALUE...]: e.g. degree=0.3 on
    half_cheetah_wind_speed_aep, wind_scale=2 on the Half-Cheetah wind tasks (`python -m
    pixel_fans.envs` lists each task's); any gym.make argument on a gym:ID."""
    method: Method = "fans"
    """fans (FANS-RL), sac (no θ, the same observation), oracle (SAC given the true θ)."""
    no_smoothness: bool = False
    """Ablation: drop the smoothness loss."""
    no_masks: bool = False
    """Ablation: no structural relationships (all masks fixed to 1)."""
    no_compact: bool = False
    """Ablation: the policy sees all of s and θ, not s^min and θ^min."""
    no_sparsity: bool = False
    """Ablation: drop the sparsity loss."""
    mixed_theta: bool = False
    """Ablation: one CF inference encoder for a mixed θ instead of separate θ^s and θ^r."""
    sparsity_weight: float = 0.1
    """k4, the weight of the masks' L1 term (D.4: 0.1). On the synthetic bench 1.0, with a mask
    warm-up, recovered the true graph of synthetic_fnmdp where 0.1 left proxy edges
    (docs/measurements.md); docs/structure.md measures recipes on generated processes."""
    mask_warmup_updates: int = 0
    """Initialisation updates under fixed dense masks before the graph is learned (0: the
    paper, from the first update)."""
    mask_gradient: MaskGradient = "straight_through"
    """How the mask logits learn: straight_through (hard draws, Gumbel-sigmoid gradient), contrast
    (the loss gap between steps drawn with and without each edge) or relaxed (soft masks)."""
    smoothness: Smoothness = "plain"
    """Smoothness loss: plain (Eq. A7), ma (moving average) or ema (C.5)."""
    total_steps: int = 20_000
    """Environment steps of policy learning (after model initialisation)."""
    init_episodes: int = 100
    """Episodes collected with a random policy to initialise the model (Tables A4-A6)."""
    init_updates: int = 2_000
    """Model updates of the initialisation (masks learned here, then fixed)."""
    start_steps: int = 1_000
    """Policy steps with random actions before SAC starts acting."""
    model_every: int = 1
    """Env steps between FN-VAE updates during policy learning (Alg. A2: every step)."""
    refresh_theta_every: int = 0
    """Policy steps between re-inferring the θ^s and θ^r of every replay slot (and pixel latent
    states) with the current FN-VAE, at the next episode end (0: never; Alg. A2 stores them once,
    when acting). A departure: it keeps what the critic's θ inputs mean in step with the model as
    it trains on (docs/paper_map.md, departure 17). FANS-RL only: the baselines store no θ."""
    model_lr_decay: float = 1.0
    """Factor on the FN-VAE's learning rates at each episode end of policy learning (1: constant).
    D.4's "decay rate 0.99" does not say per what; 0.99 here is per episode, Alg. A2's outer
    loop, so the model settles as the policy trains on it (docs/paper_map.md, departure 18)."""
    sequence_length: int = 10
    """Length k of the sequences the FN-VAE trains on."""
    model_burn_in: int = 0
    """Replay slots before each FN-VAE training window that the model runs over first, without
    gradient, so that its history LSTMs enter the window as acting's did (R2D2's burn-in); at
    least the episode length makes them match exactly (0: a fresh history at the window start,
    Alg. A1's window alone). Every window starts from the θ chain acting carried into it."""
    model_batch: int = 32
    """Sequences per FN-VAE batch (D.4: 256; the presets take fewer for speed on the CPU)."""
    sac_batch: int = 256
    """Transitions per SAC batch (D.4.2)."""
    critic_grad_clip: float = 0.0
    """Clip each SAC critic step to this global gradient norm (0: unclipped, the paper's SAC);
    10 held a FANS-RL critic that diverged unclipped (docs/learning_check.md)."""
    input_clip: float = 10.0
    """Clip the policy's standardised states (and the Oracle's true θ) to ±this many standard
    deviations of the initialisation data (0: off). Random episodes span a narrow range that
    learned gaits leave by up to 40 (a tipped-over cheetah), where critics diverged unclipped
    (docs/paper_map.md, departure 16)."""
    standardize_theta: bool = False
    """Standardise FANS-RL's inferred θ for the policy as the states and the Oracle's true θ are:
    with the mean and std of the θ the initial model infers for the initialisation episodes,
    fixed after them, then clipped to ±input_clip (False: θ as the model gives it; departure 16)."""
    critic_theta: CriticTheta = "acting"
    """The inferred θ FANS-RL's critics train on: acting (the θ each step was acted on with) or
    held (for every step, the θ inferred at the last step of its change segment, Alg. A2's θ held
    between change points, known only in hindsight; the actor keeps the θ it acts on: an
    asymmetric actor-critic, docs/paper_map.md, departure 19). FANS-RL only."""
    replay_size: int = 50_000
    """Replay capacity in env steps (D.4.2)."""
    latent_dim: int = 40
    """Latent state features of the pixel model (D.4)."""
    theta_s_dim: int = 20
    """Dimensions of the inferred θ^s (D.4: 40 latent change factors, split evenly between θ^s
    and θ^r; the cpu and debug presets take 4). Never the task's number of true factors: the
    learned masks decide which dimensions matter."""
    theta_r_dim: int = 20
    """Dimensions of the inferred θ^r (see --theta-s-dim)."""
    seed: int = 0
    """Seed of everything (envs, networks, sampling)."""
    device: Device = "auto"
    """auto: CUDA when there is one, else the CPU."""
    threads: int = 1
    """torch CPU threads (0: torch's default). One avoids oversubscribing the cores that the
    simulator and software renderer also use (docs/implementation.md)."""
    run_dir: str | None = None
    """Where the run writes config, metrics, checkpoints, graph and recording (default:
    runs/TASK-METHOD-SEED)."""
    resume: str | None = None
    """Continue the run in this folder from its newest good checkpoint, with its saved config;
    only --total-steps (to train a finished run on), --device, --threads, --rerun-spawn and
    --rerun-connect may be given with it."""
    preset: Preset = "cpu"
    """Budget and sizes: debug (tests), cpu (default without CUDA), paper (default with CUDA)."""
    eval_every: int = 5_000
    """Env steps between evaluation phases (0: only at the end)."""
    eval_episodes: int = 5
    """Episodes per evaluation, with the deterministic policy."""
    checkpoint_every: int = 5_000
    """Env steps between checkpoints (one is also written at exit)."""
    keep_checkpoints: int = 3
    """How many of the newest checkpoints to keep."""
    log_every: int = 1_000
    """Policy steps between progress lines and metric rows of the losses."""
    rerun_save: str | None = None
    """Write the Rerun recording here (default: RUN_DIR/recording.rrd)."""
    rerun_spawn: bool = False
    """Open a Rerun viewer and stream to it (warns once and goes on where none can open)."""
    rerun_connect: str | None = None
    """Stream to a running viewer at this address (e.g. rerun+http://127.0.0.1:9876/proxy)."""
    no_rerun: bool = False
    """Write no recording at all."""
    rerun_every: int = 500
    """Policy steps between logged frames / reconstructions / predictions / θ (sparse)."""
    tensorboard: bool = False
    """Also write the metrics as TensorBoard scalars to RUN_DIR/tensorboard (needs the
    tensorboard package: pip install 'pixel_fans[tensorboard]')."""
    save_video: bool = False
    """Also save each evaluation's first episode as an MP4 in RUN_DIR/videos."""

    def to_json(self) -> str:
        return json.dumps(dataclasses.asdict(self), indent=2, sort_keys=True)

    @classmethod
    def from_json(cls, text: str) -> TrainConfig:
        """The saved config; a `ValueError` for a run whose FN-VAE sized θ by the task's true
        factors (saved before θ sizes were configuration), which this version cannot rebuild."""
        values: dict[str, Any] = json.loads(text)
        if "theta_s_dim" not in values and (values.get("method") == "fans"
                                            or values.get("pixels") is not False):
            raise ValueError("this run was saved before θ sizes were configuration: its FN-VAE "
                             "has one θ dimension per true factor, which this version never "
                             "reads; start a new run")
        values.setdefault("input_clip", 0.0)  # saved before the clip existed: trained without
        names = {field.name for field in dataclasses.fields(cls)}
        return cls(**{key: value for key, value in values.items() if key in names})


PRESETS: dict[str, dict[str, Any]] = {
    "debug": dict(total_steps=120, init_episodes=2, init_updates=3, start_steps=40,
                  model_every=4, sequence_length=4, model_batch=4, sac_batch=32, replay_size=2_000,
                  latent_dim=8, theta_s_dim=4, theta_r_dim=4, image_size=16, frame_stack=2,
                  eval_every=60, eval_episodes=1, checkpoint_every=60, log_every=30,
                  rerun_every=30),
    # Sized from the measured cost of a pixel FN-VAE update at 32 px, batch 16 × 10 (about 2 s,
    # 300 + 500 of them); timed end to end, the Sawyer-Peg pixel run took 25 min on 2 cores.
    "cpu": dict(total_steps=5_000, init_episodes=20, init_updates=300, start_steps=1_000,
                model_every=10, model_batch=16, theta_s_dim=4, theta_r_dim=4, sac_batch=256,
                image_size=32, eval_every=2_500),
    "paper": dict(total_steps=200_000, init_episodes=100, init_updates=5_000, start_steps=5_000,
                  model_every=1, model_batch=32, image_size=64, eval_every=10_000),
}


def preset_defaults(preset: str) -> dict[str, Any]:
    """The dataclass defaults with `preset` applied."""
    defaults = {field.name: field.default for field in dataclasses.fields(TrainConfig)}
    defaults.update(PRESETS[preset], preset=preset)
    return defaults


def save_config(config: TrainConfig, run_dir: Path) -> None:
    """Write the resolved config (the run's single source of truth) into the run directory."""
    (run_dir / "config.json").write_text(config.to_json() + "\n")


def model_config(config: TrainConfig) -> FNVAEConfig:
    """The FN-VAE config of a run: D.4's sizes (tiny ones for `debug`) with the ablations."""
    base = FNVAEConfig.tiny() if config.preset == "debug" else FNVAEConfig()
    return replace(
        base,
        latent_dim=config.latent_dim,
        theta_s_dim=config.theta_s_dim,
        theta_r_dim=config.theta_r_dim,
        mixed_theta_encoder=config.mixed_theta,
        learn_masks=not config.no_masks,
        k_sparse=0.0 if config.no_sparsity else config.sparsity_weight,
        k_smooth=0.0 if config.no_smoothness else base.k_smooth,
        smoothness=config.smoothness,
        mask_warmup_steps=config.mask_warmup_updates,
        mask_gradient=config.mask_gradient,
        mask_anneal_steps=max(config.init_updates - config.mask_warmup_updates, 1),
    )


def agent_config(config: TrainConfig) -> AgentConfig:
    """The agent of a run: its method, its FN-VAE (`model_config`) and SAC's settings."""
    return AgentConfig(
        method=config.method, model=model_config(config),
        sac=SACConfig(batch_size=config.sac_batch, critic_grad_clip=config.critic_grad_clip),
        compact=not config.no_compact, input_clip=config.input_clip,
        standardize_theta=config.standardize_theta, critic_theta=config.critic_theta)
