"""``kgrl/FlowerDraw-v0``: the paper's flower-drawing task as a gymnasium environment."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
from gymnasium import spaces

from kgrl.envs import register_envs
from kgrl.task.canvas import TaskConfig
from kgrl.task.core import clip_actions
from kgrl.task.grid import traverse_segment
from kgrl.task.reward import Task
from kgrl.task.stroke import StandardTrajectory


class FlowerDrawEnv(gym.Env):
    r"""Draw the standard trajectory with a pen on a 600 × 500 canvas (paper §5, Figure 3).

    ## Description
    A pen starts somewhere on the canvas and moves by a bounded displacement each step. Cells
    of a 2-unit grid near the standard trajectory (a five-petal flower by default) pay a
    reward once per episode: 100 on the line, 2 in the near band, 0.05 in the far band.

    ## Observation space
    ``Box(2,)`` float32, the pen position:

    | index | meaning | min | max | unit |
    |-------|---------|-----|-----|------|
    | 0 | x (right) | 0 | width (600) | canvas unit |
    | 1 | y (up)    | 0 | height (500) | canvas unit |

    Only the position, as in the paper: the one-time reward memory makes the task not fully
    Markovian, which is part of what the paper studies (§5.3).

    ## Action space
    ``Box(-1, 1, (2,))`` float32, a displacement in units of ``max_step`` (4 units by
    default): the pen moves by ``max_step * action``, its *length* clipped to ``max_step``
    (so the box's corners are scaled back onto the disc). Normalised, as SB3 and
    ``check_env`` recommend; the batch core (:mod:`kgrl.task.core`) takes displacements in
    canvas units directly.

    ## Reward
    The sum over the cells the step's segment passes through (every cell, none skipped, see
    :mod:`kgrl.task.grid`) of their reward, for cells not yet paid in this episode.

    ## Starting state
    Uniform over the canvas from ``self.np_random``, or ``options={"start": (x, y)}``, or the
    standard trajectory's first point with ``options={"start": "standard"}``.

    ## Episode end
    Never terminates; truncates after ``task.config.episode_steps`` steps (200 for the
    flower; by default derived from the stroke's length, :meth:`TaskConfig.steps_for`). At the border the pen
    is clipped onto the canvas edge (no reward outside, since it never gets there).

    ## Arguments
    ``config`` (:class:`kgrl.task.TaskConfig`), ``standard``
    (:class:`kgrl.task.StandardTrajectory`, default the flower), ``render_mode``
    (``"rgb_array"`` or None), ``phase_map`` (a :class:`kgrl.knowledge.phase.PhaseMap`, default
    None): with it the observation is ``Box(3,)`` — x, y and the memory state's phase
    :math:`\varphi = (k + 1/2) / S \in (0, 1)` of the tracked stage :math:`k` (the tracker
    of :mod:`kgrl.knowledge.phase`; an episode starts at phase 0 from ``"standard"``, else at
    the phase of where the pen is put down).

    ## Version history
    * v0: initial version.
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 30}

    def __init__(
        self,
        config: TaskConfig | None = None,
        standard: StandardTrajectory | None = None,
        render_mode: str | None = None,
        task: Task | None = None,
        phase_map=None,
    ):
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ValueError(f"render_mode must be one of {self.metadata['render_modes']} or None, got {render_mode!r}")
        self.task = task or Task(config or TaskConfig(), standard or StandardTrajectory.flower())
        cfg = self.task.config
        self.render_mode = render_mode
        self.phase_map = phase_map
        n = 2 if phase_map is None else 3
        self.observation_space = spaces.Box(
            low=np.zeros(n, np.float32), high=np.array([cfg.width, cfg.height, 1.0][:n], np.float32), dtype=np.float32
        )
        self._phase, self._walked = 0, 0.0
        self.action_space = spaces.Box(-1.0, 1.0, (2,), dtype=np.float32)
        self._paid = np.zeros(cfg.nx * cfg.ny, dtype=bool)
        self._pos = np.zeros(2)
        self._path: list[np.ndarray] = []
        self._t = 0

    def _obs(self) -> np.ndarray:
        if self.phase_map is None:
            return self._pos.astype(np.float32)
        phi = (self._phase + 0.5) / self.phase_map.n_stages
        return np.array([self._pos[0], self._pos[1], phi], dtype=np.float32)

    def _track(self, prev: np.ndarray | None = None) -> None:
        if self.phase_map is not None:
            k, _, w = self.phase_map.track(
                np.array([self._phase]), self._pos[None], None if prev is None else prev[None], np.array([self._walked])
            )
            self._phase, self._walked = int(k[0]), float(w[0])

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        cfg = self.task.config
        start = (options or {}).get("start")
        if start is None:
            pos = self.np_random.uniform([0.0, 0.0], [cfg.width, cfg.height])
        elif isinstance(start, str):
            if start != "standard":
                raise ValueError(
                    f"options['start'] must be 'standard', an (x, y) point or None (uniform), got {start!r}"
                )
            pos = self.task.start
        else:
            try:
                pos = np.asarray(start, dtype=np.float64)
            except (TypeError, ValueError):
                pos = np.full(3, np.nan)
            if pos.shape != (2,) or not np.isfinite(pos).all():
                raise ValueError(f"options['start'] must be a finite (x, y), got {start!r}")
        self._pos = np.clip(pos, 0.0, [cfg.width, cfg.height])
        self._paid[:] = False
        self._path = [self._pos.copy()]
        self._t = 0
        if self.phase_map is not None:
            self._phase = 0 if isinstance(start, str) else int(self.phase_map.initial(self._pos[None])[0])
            self._walked = float(self.phase_map.walked_at(np.array([self._phase]), self._pos[None])[0])
            self._track()
        return self._obs(), {}

    def step(self, action):
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,) or not np.isfinite(a).all():
            raise ValueError(f"action must be a finite array of shape (2,), got {action!r}")
        cfg = self.task.config
        p0 = self._pos
        disp = clip_actions(a * cfg.max_step, cfg.max_step)
        p1 = np.clip(p0 + disp, 0.0, [cfg.width, cfg.height])
        reward = 0.0
        rmap = self.task.reward_map.ravel()
        for c in traverse_segment(p0, p1, cfg.cell, cfg.nx, cfg.ny):
            if not self._paid[c]:
                self._paid[c] = True
                reward += rmap[c]
        self._pos = p1
        self._track(p0)
        self._path.append(p1.copy())
        self._t += 1
        truncated = self._t >= cfg.episode_steps
        return self._obs(), float(reward), False, bool(truncated), {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        from kgrl.task.render import canvas_image

        return canvas_image(self.task, paths=[np.array(self._path)])


__all__ = ["FlowerDrawEnv", "register_envs"]
