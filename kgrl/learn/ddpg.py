"""DDPG baselines with stable-baselines3 on ``kgrl/FlowerDraw-v0`` (experiments 3 and 4).

* **Experiment 4, naive DDPG**: SB3's DDPG from scratch, ``steps`` = 10,000 environment
  steps, the actor evaluated every ``eval_every`` = 100 steps → 100 recorded sets.
* **Experiment 3, partially guided DDPG**: the actor is initialised from experiment 5's
  cloned knowledge network (style ``mlp``: same layers, Tanh units, same input scaling —
  the agent observes the pen position scaled to [-1, 1]², as the BC network does — so the
  weights carry over exactly); exploration actions are
  projected into the knowledge cone of §3.2 around :math:`a_{know}` at the current position
  (:func:`kgrl.knowledge.cones.project_to_cone`); for the first ``warmup_steps`` = 100 steps only the
  critic learns (the actor is frozen, SB3's ``policy_delay`` set beyond reach) and those
  steps are not counted; then 5,000 steps evaluated every 50.

Every recorded set is evaluated with the same protocol as the sampled methods
(:mod:`kgrl.task.evaluate`: 600 uniform starts × 200 steps, plus the stroke from the demos'
start). The actor's output is the env's normalised action, executed as it is (no step-length
renormalisation: the actor chooses its own step length).

Why scaled observations: on raw canvas units (0–600) a first-layer weight change of 1e-4 —
one Adam step at lr 1e-4 — moves a pre-activation by 0.06, so a few actor updates undo
a cloned knowledge policy (docs/design.md); SB3 does not normalise observations itself.
"""

from __future__ import annotations

import functools
import time
from dataclasses import asdict, dataclass, field

import numpy as np
import torch
from torch import nn

from kgrl.config import require
from kgrl.errors import ConfigError
from kgrl.knowledge.cones import ConeConfig, project_to_cone
from kgrl.task.evaluate import EvalConfig, evaluate_policy, public


@dataclass(frozen=True)
class DDPGConfig:
    """DDPG hyperparameters (SB3 names)."""

    mode: str = "naive"
    """'naive' (experiment 4) or 'guided' (experiment 3)."""
    steps: int = 0
    """Counted environment steps (0 = the paper's: 10,000 naive, 5,000 guided)."""
    eval_every: int = 0
    """Steps between recorded evaluations (0 = the paper's: 100 naive, 50 guided)."""
    warmup_steps: int = 100
    """Guided: uncounted steps at the start in which only the critic learns."""
    learning_rate: float = 1e-3
    """Adam learning rate of the critic."""
    actor_lr: float = 0.0
    """Adam learning rate of the actor (0 = 1e-4 naive, 1e-5 guided: slow enough that a
    pre-trained actor keeps the knowledge policy's return while the critic learns;
    docs/design.md)."""
    reward_scale: float = 0.01
    """Rewards are multiplied by this for learning (100-point cells otherwise give Q values
    in the thousands and huge actor gradients); evaluation uses the true rewards."""
    buffer_size: int = 100_000
    """Replay buffer size."""
    batch_size: int = 256
    """Minibatch size."""
    learning_starts: int = 100
    """Naive: uniformly random steps before learning (SB3 warm-up)."""
    tau: float = 0.005
    """Target network soft-update rate."""
    gamma: float = 0.99
    """Discount."""
    noise_sigma: float = 0.2
    """Gaussian exploration noise, in normalised action units."""
    hidden: int = 128
    """Actor hidden width (two Tanh layers, as kgrl.learn.bc's mlp style)."""
    critic_hidden: int = 256
    """Critic hidden width (two layers)."""
    seed: int = 0
    """Seed of SB3 (networks, noise, replay sampling) and of the env's start states."""

    def __post_init__(self) -> None:
        if self.mode not in ("naive", "guided"):
            raise ConfigError(f"mode must be 'naive' or 'guided', got {self.mode!r}")
        require(
            self,
            "non_negative",
            "steps",
            "eval_every",
            "warmup_steps",
            "actor_lr",
            "learning_starts",
            "seed",
            "noise_sigma",
        )
        require(self, "positive", "learning_rate", "reward_scale")
        require(self, "at_least_one", "buffer_size", "batch_size", "hidden", "critic_hidden")
        require(self, "fraction", "tau", "gamma")

    @property
    def total_steps(self) -> int:
        return self.steps or (10_000 if self.mode == "naive" else 5_000)

    @property
    def every(self) -> int:
        return self.eval_every or (100 if self.mode == "naive" else 50)


@functools.cache
def _sb3_classes() -> tuple[type, type, type]:
    """``(Policy, ConeDDPG, EveryStep)``: kgrl's SB3 classes, defined on first use
    (stable-baselines3 is imported only where DDPG runs)."""
    from stable_baselines3 import DDPG
    from stable_baselines3.common.callbacks import BaseCallback
    from stable_baselines3.common.utils import polyak_update
    from stable_baselines3.td3.policies import TD3Policy

    class Policy(TD3Policy):  # DDPG's "MlpPolicy"
        def set_training_mode(self, mode: bool) -> None:
            """Nothing to switch: the networks have no dropout or batch norm, so train and
            eval mode compute the same. SB3 switches twice per environment step, walking
            every module; skipping it saves ~5 % of a run, weights identical to the bit
            (tested)."""
            self.training = mode

    class ConeDDPG(DDPG):
        """SB3's DDPG with separate actor and critic learning rates, the critic-only warm-up
        and exploration projected into the knowledge cone (set by :func:`make_ddpg`:
        ``ddpg_config``, ``cone_fn``, ``cone``, ``cone_env``)."""

        critic_only = False
        """Set by :func:`warm_up_critic`: the actor is frozen, the critic and its target learn."""

        def train(self, gradient_steps: int, batch_size: int = 100) -> None:
            super().train(gradient_steps, batch_size)
            if self.critic_only:
                # SB3 soft-updates the target networks only together with the (delayed) actor
                # update, which the warm-up keeps out of reach: without this the critic's
                # bootstrap target would stay at its random initialisation. One update per
                # gradient step (DDPG's default: one gradient step per call).
                for _ in range(gradient_steps):
                    polyak_update(self.critic.parameters(), self.critic_target.parameters(), self.tau)

        def _update_learning_rate(self, optimizers):  # separate actor / critic rates
            config = self.ddpg_config
            for g in self.critic.optimizer.param_groups:
                g["lr"] = config.learning_rate
            for g in self.actor.optimizer.param_groups:
                g["lr"] = config.actor_lr or (1e-4 if config.mode == "naive" else 1e-5)

        def _sample_action(self, learning_starts, action_noise=None, n_envs=1):
            action, buffer_action = super()._sample_action(learning_starts, action_noise, n_envs)
            if self.cone_fn is not None:
                buffer_action = _into_cone(self, buffer_action, n_envs)
                action = buffer_action
            return action, buffer_action

    class EveryStep(BaseCallback):
        """Calls ``fn(timesteps)`` after every environment step (``fn`` False: stop)."""

        def __init__(self, fn):
            super().__init__()
            self.fn = fn

        def _on_step(self) -> bool:
            return self.fn(self.num_timesteps)

    return Policy, ConeDDPG, EveryStep


def _into_cone(model, buffer_action: np.ndarray, n_envs: int) -> np.ndarray:
    """``model``'s exploration actions (normalised, ``(n_envs, 2)``) projected into the cone
    ``model.cone`` around ``model.cone_fn``'s knowledge directions at the pens' positions
    (read from the scaled observations), clipped to the action box, float32."""
    tc = model.cone_env.unwrapped.task.config
    L = tc.max_step
    half = np.array([tc.width / 2, tc.height / 2])
    pos = np.asarray(model._last_obs, dtype=np.float64).reshape(n_envs, 2) * half + half
    a = project_to_cone(buffer_action * L, model.cone_fn(pos), model.cone) / L
    return np.clip(a, -1, 1).astype(np.float32)


def make_ddpg(env, config: DDPGConfig, cone_fn=None, reference: bool = False, cone: ConeConfig = ConeConfig()):
    """An SB3 DDPG whose exploration is optionally projected into a cone.

    ``cone_fn(positions (n, 2)) -> a_know (n, 2)`` (units) enables the projection into the
    cone ``cone`` (the run's :class:`ConeConfig`: opening angle and lengths).
    ``reference``: SB3's own ``"MlpPolicy"`` and torch's default Adam, without the two
    speed-ups below (the tests' oracle: both learn the same weights to the bit).
    """
    from stable_baselines3.common.logger import Logger
    from stable_baselines3.common.noise import NormalActionNoise

    Policy, ConeDDPG, _ = _sb3_classes()
    noise = NormalActionNoise(np.zeros(2), config.noise_sigma * np.ones(2))
    # the multi-tensor Adam: the same arithmetic as the per-tensor loop torch uses on CPU by
    # default, to the bit, ~5 % faster here
    kwargs = {} if reference else dict(optimizer_kwargs=dict(foreach=True))
    model = ConeDDPG(
        "MlpPolicy" if reference else Policy,
        env,
        learning_rate=config.learning_rate,
        buffer_size=config.buffer_size,
        learning_starts=config.learning_starts if config.mode == "naive" else 0,
        batch_size=config.batch_size,
        tau=config.tau,
        gamma=config.gamma,
        action_noise=noise,
        policy_kwargs=dict(
            net_arch=dict(pi=[config.hidden, config.hidden], qf=[config.critic_hidden, config.critic_hidden]),
            activation_fn=nn.Tanh,
            **kwargs,
        ),
        seed=config.seed,
        device="cpu",
        verbose=0,
    )
    model.ddpg_config, model.cone_fn, model.cone, model.cone_env = config, cone_fn, cone, env
    # a logger that writes nothing: SB3's default makes an empty /tmp/SB3-<time> folder per run
    model.set_logger(Logger(folder=None, output_formats=[]))
    return model


def warm_up_critic(model, steps: int) -> None:
    """``steps`` environment steps in which only the critic (and its target) learn; the actor
    and the actor's target stay exactly as they are (experiment 3's warm-up)."""
    model.critic_only, model.policy_delay = True, 10**12  # the actor update never comes
    try:
        model.learn(steps, progress_bar=False, reset_num_timesteps=model.num_timesteps == 0)
    finally:
        model.critic_only, model.policy_delay = False, 1


def load_bc_into_actor(model, net) -> None:
    """Copy a :class:`kgrl.learn.networks.MLPPolicy`'s layers into the DDPG actor and its target (both
    read positions scaled to [-1, 1]², so the weights carry over unchanged)."""
    mu = model.actor.mu
    src = net.net
    if [type(m) for m in mu] != [type(m) for m in src] or mu[0].weight.shape != src[0].weight.shape:
        raise ConfigError(f"actor {list(mu)} and BC network {list(src)} differ in structure")
    with torch.no_grad():
        for dst_m, src_m in zip(mu, src):
            if isinstance(dst_m, nn.Linear):
                dst_m.weight.copy_(src_m.weight)
                dst_m.bias.copy_(src_m.bias)
    model.actor_target.load_state_dict(model.actor.state_dict())


def scale_obs(pos: np.ndarray, task_config) -> np.ndarray:
    """Canvas units → [-1, 1]² (the BC networks' input scaling)."""
    half = np.array([task_config.width / 2, task_config.height / 2])
    return (np.asarray(pos, dtype=np.float64) - half) / half


def scaled_env(task):
    """``kgrl/FlowerDraw-v0`` on ``task`` with observations scaled to [-1, 1]² and a
    200-step time limit."""
    import gymnasium as gym
    from gymnasium import spaces

    from kgrl.task.env import FlowerDrawEnv

    env = gym.wrappers.TimeLimit(FlowerDrawEnv(task=task), task.config.episode_steps)
    box = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
    return gym.wrappers.TransformObservation(env, lambda o: scale_obs(o, task.config).astype(np.float32), box)


def actor_policy(model, task_config):
    """``policy(pos (n, 2)) -> actions (n, 2)`` in units, from the deterministic actor."""

    def policy(pos):
        x = torch.as_tensor(scale_obs(pos, task_config), dtype=torch.float32)
        with torch.no_grad():
            a = model.actor(x).numpy()
        return a.astype(np.float64) * task_config.max_step

    return policy


@dataclass
class _Sets:
    """The recorded sets of a DDPG run: every ``config.every`` counted steps (those after the
    ``offset`` uncounted warm-up steps) the actor is evaluated with the sampled methods'
    protocol from the demonstrations' ``start``; the paths of the sets in ``keep_sets``
    (1-based) are kept."""

    task: object
    start: np.ndarray
    policy: object
    config: DDPGConfig
    eval_cfg: EvalConfig
    keep_sets: tuple
    offset: int = 0
    history: list = field(default_factory=list)
    kept: dict = field(default_factory=dict)

    def __call__(self, timesteps: int) -> bool:
        """After environment step ``timesteps`` (SB3's count): a set if one is due."""
        n = timesteps - self.offset
        if n > 0 and n % self.config.every == 0:
            keep = (len(self.history) + 1) in self.keep_sets
            # every evaluation (the curve's, the initial policy's, the last set's) draws from
            # the demonstrations' start itself: evaluate_policy searches no pen-down point
            ev = evaluate_policy(self.task, self.policy, self.start, self.eval_cfg, keep_paths=keep)
            self.history.append({"set": len(self.history) + 1, "step": n, **public(ev)})
            if keep:
                self.kept[len(self.history)] = (ev["_paths"], ev["_start_path"])
        return True


def _learning_env(task, config: DDPGConfig):
    """:func:`scaled_env` with rewards times ``reward_scale``, seeded (its start states and
    its action space)."""
    import gymnasium as gym

    env = gym.wrappers.TransformReward(scaled_env(task), lambda r: config.reward_scale * r)
    env.reset(seed=config.seed)
    env.action_space.seed(config.seed)
    return env


def _knowledge_directions(know, config: DDPGConfig, bc_net):
    """Guided DDPG's ``cone_fn``: the knowledge's unit action at each position (its target
    times drawn from a generator of the run's seed); None for naive DDPG. Guided needs
    experiment 5's cloned network ``bc_net``."""
    from kgrl.knowledge.cones import unit

    if config.mode != "guided":
        return None
    if bc_net is None:
        raise ConfigError("guided DDPG needs experiment 5's cloned knowledge network (style mlp)")
    rng = np.random.default_rng(config.seed)
    return lambda pos: unit(know.knowledge_action(pos, rng))


def run_ddpg(
    task,
    know,
    config: DDPGConfig,
    eval_cfg: EvalConfig = EvalConfig(),
    bc_net=None,
    progress: bool = False,
    keep_sets=(3, 20, 50, 100),
    cone: ConeConfig = ConeConfig(),
) -> dict:
    """Train and evaluate; returns ``history`` (one entry per recorded set), the 600 paths of
    the sets in ``keep_sets`` (1-based set indices) and timings."""
    torch.set_num_threads(1)
    env = _learning_env(task, config)
    model = make_ddpg(env, config, _knowledge_directions(know, config, bc_net), cone=cone)
    if bc_net is not None:
        load_bc_into_actor(model, bc_net)
    policy = actor_policy(model, task.config)
    sets = _Sets(task, know.start, policy, config, eval_cfg, keep_sets)
    t0 = time.perf_counter()
    initial = public(evaluate_policy(task, policy, know.start, eval_cfg))
    if config.mode == "guided" and config.warmup_steps > 0:
        warm_up_critic(model, config.warmup_steps)
        sets.offset = config.warmup_steps
    every_step = _sb3_classes()[2]
    model.learn(config.total_steps, callback=every_step(sets), reset_num_timesteps=False, progress_bar=progress)
    wall = time.perf_counter() - t0
    return {
        "config": asdict(config),
        "initial": initial,
        "history": sets.history,
        "final": sets.history[-1] if sets.history else initial,
        "wall_time_s": wall,
        "model": model,
        "policy": policy,
        "kept_paths": sets.kept,
    }


__all__ = [
    "DDPGConfig",
    "make_ddpg",
    "warm_up_critic",
    "load_bc_into_actor",
    "actor_policy",
    "run_ddpg",
    "scaled_env",
    "scale_obs",
]
