"""The gymnasium registration of kgrl's environment: gymnasium alone is imported here, the
env's module only when ``gym.make`` builds one (so ``import kgrl`` stays light)."""

from __future__ import annotations

ENV_ID = "kgrl/FlowerDraw-v0"


def register_envs() -> None:
    """Register ``kgrl/FlowerDraw-v0`` (idempotent)."""
    import gymnasium as gym

    if ENV_ID not in gym.registry:
        gym.register(
            id=ENV_ID, entry_point="kgrl.task.env:FlowerDrawEnv", max_episode_steps=None
        )  # the env truncates at its stroke's own budget


__all__ = ["ENV_ID", "register_envs"]
