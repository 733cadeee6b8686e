"""Training configuration: plain frozen dataclasses read strictly from TOML
(configs/training/<name>.toml); variants are functions returning modified copies.

Every default below is the paper's value where the paper gives one (Appendix A.2-A.4, §5.1.2);
the TOML files state the values actually used and why they differ.
"""

from __future__ import annotations

from dataclasses import MISSING, dataclass, field, replace
from pathlib import Path
from typing import Mapping

from spacecrawl.config import Section, load_toml, resolve_config
from spacecrawl.control.docking import DockGateOptions
from spacecrawl.control.lead import LeadOptions
from spacecrawl.control.randomize import NoiseConfig, Randomization
from spacecrawl.learn.imitation import ImitationConfig
from spacecrawl.learn.rewards import DEFAULT_WEIGHTS
from spacecrawl.learn.targets import CrawlParams

@dataclass(frozen=True)
class CurriculumConfig:  # §5.1.2: body range grows by `step` whenever the mean body error < threshold
    start: float = 0.0
    step: float = 0.1
    error_threshold: float = 0.05
    min_episodes: int = 32  # episodes averaged before a decision


@dataclass(frozen=True)
class LibraryConfig:  # the plan library that `targets = "plans"` trains on (learn/plan_library.py)
    n_plans: int = 12
    seed: int = 0
    crawl_scenario: str = "case1-x"  # docked-start template (its goal is redrawn)
    approach_scenario: str = "case2-approach"  # free-start template
    approach_share: float = 0.25  # share of plans that start free, above the surface
    distance: tuple[float, float] = (0.4, 1.4)  # m, body travel, direction uniform in the plane
    # s; a few fixed horizons, so that plans share their symbolic problem (the solver cache is keyed
    # by structure, and a new structure costs ~40 s of solver set-up)
    durations: tuple[float, ...] = (12.0, 16.0, 20.0)
    yaw_deg: float = 20.0  # +- goal yaw change
    directory: str = ""  # where plans are cached; "" = OUT/library


@dataclass(frozen=True)
class EnvConfig:
    episode_s: float = 15.0
    # s before a plan's start at which a window may begin (learn/env.py `_draw_clean`): such a window
    # starts at the plan's start and is shorter by its lead; 0 = a start uniform over the plan's samples
    window_lead_s: float = 0.0
    joint_action_scale: float = 0.25  # rad per unit action, around the base's joint targets
    thrust_action_scale: float = 20.0  # N per unit action
    # m, rad per unit of the residual's 6-D body-offset action (learn/residual.py `body_map`); 0, 0: none
    body_action_scale: tuple[float, float] = (0.0, 0.0)
    # the action mode: added to the base controller's command (learn/residual.py), or False: the
    # paper's direct joint targets about the nominal stance
    residual: bool = True
    preview_s: tuple[float, ...] = (0.2, 0.5)
    # the target source (learn/env.py): "plans" (windows of planner trajectories, learn/plan_library.py)
    # or "crawl" (synthetic crawls with the distance curriculum, learn/crawl_library.py)
    targets: str = "plans"
    randomize_share: float = 0.5  # share of episodes with the A.3 perturbation and noise
    epsilon: float = 1e-5  # inside the log tracking terms (A.2)
    reward_weights: Mapping[str, float] = field(default_factory=lambda: dict(DEFAULT_WEIGHTS))
    # term -> bound on its weighted per-step value (learn/rewards.py `compute`); absent = unbounded (paper)
    reward_clip: Mapping[str, float] = field(default_factory=dict)
    crawl: CrawlParams = CrawlParams()
    randomization: Randomization = Randomization()  # [env.randomization], its noise [env.noise]
    curriculum: CurriculumConfig = CurriculumConfig()
    library: LibraryConfig = LibraryConfig()
    # "plans": the residual's base controller (control/lead.py); the defaults are the impedance baseline
    base: LeadOptions = LeadOptions()


@dataclass(frozen=True)
class PolicyConfig:
    actor_hidden: tuple[int, ...] = (512, 512, 512)
    critic_hidden: tuple[int, ...] = (512, 512, 512)
    activation: str = "elu"
    init_std: float = 1.0
    # exploration std of the thrust and body-offset action groups; 0: init_std (one std for all)
    init_std_thrust: float = 0.0
    init_std_body: float = 0.0
    obs_normalization: bool = True
    output_gain: float = 0.01  # actor output layer scaled so the untrained policy is the reference


@dataclass(frozen=True)
class PPOConfig:  # Appendix A.4
    epochs: int = 8
    mini_batches: int = 4
    clip: float = 0.2
    entropy: float = 0.01
    gamma: float = 0.99
    lam: float = 0.95
    desired_kl: float = 0.01
    learning_rate: float = 1e-3
    # the actor's and the critic's own learning rates (learn/ppo.py); 0: learning_rate
    actor_learning_rate: float = 0.0
    critic_learning_rate: float = 0.0
    schedule: str = "adaptive"  # adaptive (KL-driven, A.4; the actor's rate only) or fixed
    lr_min: float = 1e-5  # bounds of the adaptive actor rate (rsl_rl's)
    lr_max: float = 1e-2
    # an update stops its actor steps once a mini-batch's KL exceeds kl_stop * desired_kl; 0: never
    kl_stop: float = 0.0
    # weight of the anchor to the actor PPO starts from (learn/ppo.py), decaying linearly to 0 over
    # anchor_decay actor updates (0: constant); 0: no anchor
    anchor_weight: float = 0.0
    anchor_decay: int = 0
    # the actor's observation normalizer stops learning once PPO starts from an imitated actor
    freeze_normalizer: bool = False
    value_loss_coef: float = 1.0
    max_grad_norm: float = 1.0
    clipped_value_loss: bool = True  # rsl_rl's default; it limits value changes to +-clip per update
    # iterations at the start in which only the critic learns (the actor's parameters are frozen):
    # for a residual policy, advantages from an untrained critic are noise that moves the actor away
    # from its base before there is anything to learn from (cf. Silver et al. 2018, residual policy
    # learning, which trains the critic on the initial policy first). 0 = off (the paper).
    critic_warmup: int = 0
    # the warm-up also lasts until the critic's explained variance on a rollout reaches this (0: off),
    # for at most critic_warmup_max iterations
    critic_warmup_ev: float = 0.0
    critic_warmup_max: int = 0
    # append every mini-batch's left-right mirror image (learn/symmetry.py; rsl_rl's symmetry data
    # augmentation, Mittal et al. 2024): twice the data for the price of the update only
    symmetry: bool = False


@dataclass(frozen=True)
class SimConfig:
    """The training model (sim/engine.py SimModel); evaluation always steps the robot config's own."""

    integrator: str = ""  # "" = the robot config's (RK4); or "implicitfast", "Euler", "implicit"
    timestep: float = 0.0  # s, 0 = the robot config's (5 ms)
    contacts: str = "all"  # "all", "surface" or "body" (robot/model_builder.py build_model)
    multiccd: bool = True  # MuJoCo's multi-point convex collision (sim/engine.py SimModel)
    plane: bool = False  # a flat plate collides as its top face's plane (sim/engine.py SimModel)
    backend: str = "mujoco"  # "mujoco" (C, mujoco.batch) or "warp" (MuJoCo Warp, sim/warp_batch.py)
    device: str = "cpu"  # Warp device of the warp backend ("cpu", "cuda:0")

    def model(self):
        from spacecrawl.sim.engine import SimModel

        return SimModel(self.integrator or None, self.timestep or None, self.contacts, self.multiccd, self.plane)


@dataclass(frozen=True)
class TrainConfig:
    name: str
    envs: int = 8192
    steps_per_env: int = 24
    iterations: int = 25000
    save_interval: int = 50
    n_threads: int = 2
    seed: int = 1
    env: EnvConfig = EnvConfig()
    policy: PolicyConfig = PolicyConfig()
    ppo: PPOConfig = PPOConfig()
    sim: SimConfig = SimConfig()
    # the direct actor's warm start: DAgger on the impedance controller of [env.base] (learn/imitation.py)
    imitation: ImitationConfig = ImitationConfig()


def with_overrides(cfg: TrainConfig, *, envs: int | None = None, iterations: int | None = None,
                   seed: int | None = None, n_threads: int | None = None) -> TrainConfig:
    """A copy with the command-line overrides applied (None keeps the config's value)."""
    kw = {k: v for k, v in dict(envs=envs, iterations=iterations, seed=seed, n_threads=n_threads).items()
          if v is not None}
    return replace(cfg, **kw)


def _read(cls, sec: Section, **nested):
    """Fill dataclass `cls` from a section, defaults for absent keys; nested dataclasses given."""
    kw = dict(nested)
    for name, f in cls.__dataclass_fields__.items():
        if name in kw or not sec.has(name):
            continue
        default = f.default if f.default is not MISSING else (
            f.default_factory() if f.default_factory is not MISSING else None)
        if isinstance(default, bool):
            kw[name] = sec.boolean(name)
        elif isinstance(default, int):
            kw[name] = sec.integer(name, minimum=0)
        elif isinstance(default, float):
            kw[name] = sec.number(name)
        elif isinstance(default, str):
            kw[name] = sec.string(name)
        elif isinstance(default, tuple):
            fixed = name.startswith("init_body") or name == "body_action_scale"
            v = sec.vector(name, len(default) if fixed else None)
            kw[name] = tuple(int(x) for x in v) if default and isinstance(default[0], int) else v
    sec.done()
    return cls(**kw)


def _term_table(env_sec: Section, name: str, positive: bool = False) -> dict[str, float]:
    """A table `[env.<name>]` of reward-term names to numbers (absent: empty)."""
    out: dict[str, float] = {}
    if not env_sec.has(name):
        return out
    sec = env_sec.section(name, {})
    for k in sec.data:
        if k not in DEFAULT_WEIGHTS:
            sec.fail(f"env.{name}.{k}", f"is not a reward term (terms: {', '.join(DEFAULT_WEIGHTS)})")
        out[k] = sec.number(k)
        if positive and not out[k] > 0.0:
            sec.fail(f"env.{name}.{k}", "must be > 0")
    sec.done()
    return out


def _base_options(sec: Section) -> LeadOptions:
    """[env.base], its dock gate as [env.base.gate] (control/docking.py DockGateOptions)."""
    for key in DockGateOptions.__dataclass_fields__:
        if sec.has(f"dock_{key}"):
            sec.fail(f"env.base.dock_{key}", f"is now [env.base.gate] {key}")
    return _read(LeadOptions, sec, gate=_read(DockGateOptions, sec.section("gate", {})))


def load_train_config(name_or_path: str | Path) -> TrainConfig:
    path = resolve_config(name_or_path, "training")
    root = Section(load_toml(path, "training"), "", str(path))
    env_sec = root.section("env", {})
    weights = dict(DEFAULT_WEIGHTS, **_term_table(env_sec, "rewards"))
    clip = _term_table(env_sec, "reward_clip", positive=True)
    env = _read(EnvConfig, env_sec, reward_weights=weights, reward_clip=clip,
                crawl=_read(CrawlParams, env_sec.section("crawl", {})),
                randomization=_read(Randomization, env_sec.section("randomization", {}),
                                    noise=_read(NoiseConfig, env_sec.section("noise", {}))),
                curriculum=_read(CurriculumConfig, env_sec.section("curriculum", {})),
                library=_read(LibraryConfig, env_sec.section("library", {})),
                base=_base_options(env_sec.section("base", {})))
    if env.targets not in ("crawl", "plans"):
        env_sec.fail("env.targets", f"must be \"crawl\" or \"plans\" (got {env.targets!r})")
    env = replace(env, crawl=replace(env.crawl, episode_s=env.episode_s))
    cfg = _read(TrainConfig, root, name=Path(path).stem, env=env,
                policy=_read(PolicyConfig, root.section("policy", {})), ppo=_read(PPOConfig, root.section("ppo", {})),
                sim=_read(SimConfig, root.section("sim", {})),
                imitation=_read(ImitationConfig, root.section("imitation", {})))
    if cfg.imitation.rounds and (cfg.env.residual or any(cfg.env.body_action_scale)):
        root.fail("imitation.rounds", "imitates into direct actions: needs env.residual = false and no body action")
    if cfg.imitation.rounds and (cfg.imitation.steps_per_round < 1 or cfg.imitation.batch_size < 1):
        root.fail("imitation.steps_per_round/batch_size", "must be >= 1")
    from spacecrawl.robot.model_builder import CONTACTS

    if cfg.sim.integrator not in ("", "RK4", "implicitfast", "Euler", "implicit"):
        root.fail("sim.integrator", f"must be RK4, implicitfast, Euler or implicit (got {cfg.sim.integrator!r})")
    if cfg.sim.backend not in ("mujoco", "warp"):
        root.fail("sim.backend", f"must be mujoco or warp (got {cfg.sim.backend!r})")
    if cfg.sim.contacts not in CONTACTS:
        root.fail("sim.contacts", f"must be one of {', '.join(CONTACTS)} (got {cfg.sim.contacts!r})")
    if cfg.envs < 1 or cfg.steps_per_env < 1 or cfg.ppo.mini_batches < 1:
        root.fail("envs/steps_per_env/ppo.mini_batches", "must be >= 1")
    if not 0.0 <= cfg.env.window_lead_s <= cfg.env.episode_s:
        env_sec.fail("env.window_lead_s", f"must be >= 0 and <= episode_s ({cfg.env.episode_s} s)")
    if min(cfg.env.body_action_scale) < 0:
        env_sec.fail("env.body_action_scale", "must be >= 0 (m, rad per unit action)")
    if any(cfg.env.body_action_scale) and cfg.ppo.symmetry:
        root.fail("ppo.symmetry", "has no mirror for the body action yet: set env.body_action_scale = [0.0, 0.0]")
    return cfg
