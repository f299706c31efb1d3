"""Learning (paper §4.2–4.3, and the baselines): sampled-state RL, reading its policy,
behaviour cloning, DDPG (SB3) and CMA-ES.

| module | what |
|---|---|
| :mod:`~kgrl.learn.sampled_rl` | :class:`SampledRL`: guided / naive RL on sampled states (§4.2) |
| :mod:`~kgrl.learn.rl_config` | :class:`RLConfig`: its hyperparameters and the rule that picks the state |
| :mod:`~kgrl.learn.reader` | :class:`PolicyReader`: a sampled policy read between sample points |
| :mod:`~kgrl.learn.bc` | behaviour cloning into a torch network (§4.3): the fit, inference, saving |
| :mod:`~kgrl.learn.networks` | the networks it fits (mlp, fourier, rbf; the phase state's) |
| :mod:`~kgrl.learn.ddpg` | experiments 3–4: DDPG with stable-baselines3 |
| :mod:`~kgrl.learn.cmaes` | beyond the paper: CMA-ES on the ProMP |

Names are imported lazily (torch is only loaded when a network is needed).
"""

from kgrl._lazy import lazy

_NAMES = {
    "RLConfig": "kgrl.learn.rl_config",
    "SampledRL": "kgrl.learn.sampled_rl",
    "PolicyReader": "kgrl.learn.reader",
    "BCConfig": "kgrl.learn.bc_config",
    "train_bc": "kgrl.learn.bc",
    "as_policy": "kgrl.learn.bc",
    "load_network": "kgrl.learn.bc",
    "save_network": "kgrl.learn.bc",
    "predict": "kgrl.learn.bc",
    "make_network": "kgrl.learn.networks",
    "DDPGConfig": "kgrl.learn.ddpg",
    "run_ddpg": "kgrl.learn.ddpg",
    "CMAConfig": "kgrl.learn.cmaes",
    "run_cmaes": "kgrl.learn.cmaes",
}
__getattr__, __dir__ = lazy(__name__, _NAMES)
__all__ = list(_NAMES)
