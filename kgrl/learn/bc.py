r"""Behaviour cloning of a sampled policy into a smooth torch network (paper §4.3).

A network (:mod:`kgrl.learn.networks`) maps a canvas position (units) to an action in units
of ``max_step`` (:math:`\tanh` output, so :math:`[-1, 1]^2` — the gymnasium env's action
space); multiply by ``max_step`` for a displacement. Styles: ``mlp``, ``fourier`` (the
default) and ``rbf``, and the phase state's ``PhaseFourierPolicy``.

Training data: the sample points with their actions, plus ``augment`` jittered copies of
each point (Gaussian, ``jitter`` units) labelled by reading the sampled policy there
(:class:`kgrl.learn.reader.PolicyReader`), which fills the space between sample points.
"""

from __future__ import annotations

from dataclasses import asdict
from pathlib import Path

import numpy as np
import torch
from torch import nn

from kgrl.errors import ConfigError, RunFolderError
from kgrl.io import atomic_write_bytes, atomic_write_json
from kgrl.knowledge.phase import phase_feature
from kgrl.learn.bc_config import BCConfig, MLPNet
from kgrl.learn.networks import STYLES, FourierPolicy, MLPPolicy, PhaseFourierPolicy, RBFPolicy, make_network
from kgrl.learn.reader import PolicyReader
from kgrl.learn.threads import ThreadTuner, free_cores
from kgrl.migrations import VERSION
from kgrl.task import TaskConfig


def training_data(
    points: np.ndarray, actions: np.ndarray, reader, config: BCConfig, task_config: TaskConfig, extra=None
) -> tuple[np.ndarray, np.ndarray]:
    """Inputs ``(n·(1+augment), 2)`` and targets in units of ``max_step`` (unit disk).

    Jittered points are labelled by reading the policy there at the mean length of
    ``actions`` (so a fixed-length sampled policy gives fixed-length labels). ``extra``:
    ``(inputs, actions in units)`` appended after them (the states of the network's own
    drawings, :mod:`kgrl.learn.repair`)."""
    rng = np.random.default_rng(config.seed)
    phase = getattr(reader, "pmap", None) is not None
    length = float(np.linalg.norm(actions, axis=1).mean())
    x = [points]
    y = [actions]
    if phase:  # (position, phase): the states with their stages
        stage = reader.stage
        x = [np.column_stack([points, phase_feature(stage, reader.pmap.n_stages)])]
    for _ in range(config.augment):
        p = np.clip(points + rng.normal(0, config.jitter, points.shape), 0, [task_config.width, task_config.height])
        if phase:  # a jittered state keeps its phase; the tracker says which pass it reads
            k, row = reader.rows(stage, p)
            x.append(np.column_stack([p, phase_feature(k, reader.pmap.n_stages)]))
            y.append(PolicyReader._combine(reader.w[row], actions[reader.idx[row]], length))
        else:
            x.append(p)
            y.append(reader.read(actions, p, length))
    if extra is not None:
        x.append(np.asarray(extra[0], dtype=np.float64))
        y.append(np.asarray(extra[1], dtype=np.float64))
    y = np.concatenate(y) / task_config.max_step
    n = np.linalg.norm(y, axis=1, keepdims=True)
    y = y / np.maximum(n, 1.0) * 0.999  # inside tanh's range
    return np.concatenate(x), y


def train_bc(
    points: np.ndarray,
    actions: np.ndarray,
    reader,
    config: BCConfig = BCConfig(),
    task_config: TaskConfig = TaskConfig(),
    extra=None,
    init: nn.Module | None = None,
    iterations: int | None = None,
) -> tuple[nn.Module, dict]:
    """Fit a network to the sampled policy; returns it and fit statistics.

    Fit error is reported on the sample points themselves: the RMS action error (units)
    and the mean angle error (degrees). ``extra`` adds labelled states to the training data
    (:func:`training_data`); ``init`` starts from that network's weights (a copy; it is left
    as it is) and ``iterations`` replaces the config's count — a refit
    (:func:`kgrl.learn.repair.clone`).
    """
    from threadpoolctl import threadpool_limits

    threads = torch.get_num_threads()  # restored after the fit
    tuner = ThreadTuner.for_config(config.threads)
    try:  # numpy's BLAS on one: L-BFGS-B's small vector ops only lose to thread start-up
        with threadpool_limits(limits=1, user_api="blas"):
            net = make_network(config, task_config, phase=getattr(reader, "pmap", None) is not None)
            if init is not None:
                net.load_state_dict(init.state_dict())
            x, y = training_data(points, actions, reader, config, task_config, extra)
            n_iter = fit_iterations(config) if iterations is None else iterations
            loss = _fit(net, x, y, config, n_iter, tuner)
            stats = {
                "style": config.style,
                "params": int(sum(p.numel() for p in net.parameters())),
                "iterations": int(n_iter),
                "final_loss": float(loss.item()),
                **_fit_errors(net, x[: len(points)], actions, task_config),
            }
        stats["threads"] = tuner.chosen or [tuner.best]
        return net, stats
    finally:
        torch.set_num_threads(threads)


def _fit(net: nn.Module, x: np.ndarray, y: np.ndarray, config: BCConfig, n_iter: int, tuner: ThreadTuner):
    """Fit ``net``'s head to targets ``y`` at inputs ``x`` (the features computed once) for
    ``n_iter`` L-BFGS iterations or Adam steps (cosine-annealed); returns the last loss, the
    mean squared action error in units of ``max_step`` (with L-BFGS: plus the weight decay)."""
    Y = torch.as_tensor(y, dtype=torch.float32)
    with torch.no_grad():
        F = net.for_fit(net.features(torch.as_tensor(x, dtype=torch.float32)))
    params = list(net.parameters())

    def objective():
        loss = ((net.head(F) - Y) ** 2).sum(-1).mean()
        if config.optimizer == "lbfgs" and config.weight_decay:
            loss = loss + config.weight_decay * sum((p**2).sum() for p in params)
        return loss

    if config.optimizer == "lbfgs":
        return _fit_lbfgs(params, objective, n_iter, tuner)
    opt = torch.optim.Adam(params, lr=config.lr, weight_decay=config.weight_decay)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, n_iter)

    def loss_and_backward():
        loss = objective()
        loss.backward()
        return loss

    for _ in range(n_iter):
        opt.zero_grad()
        loss = tuner(loss_and_backward)
        opt.step()
        sched.step()
    return loss


def _fit_errors(net: nn.Module, points: np.ndarray, actions: np.ndarray, task_config: TaskConfig) -> dict:
    """The fit's error on the sample points themselves: the RMS action error (units) and the
    mean angle error (degrees) of ``net``'s actions against ``actions``."""
    pred = predict(net, points, task_config)
    err = pred - actions
    cos = (pred * actions).sum(1) / np.maximum(np.linalg.norm(pred, axis=1) * np.linalg.norm(actions, axis=1), 1e-9)
    return {
        "rms_error": float(np.sqrt((err**2).sum(1).mean())),
        "mean_angle_error_deg": float(np.degrees(np.arccos(np.clip(cos, -1, 1))).mean()),
    }


def fit_iterations(config: BCConfig) -> int:
    """A first fit's optimisation steps: ``mlp_epochs`` L-BFGS iterations for the mlp style
    with L-BFGS, else ``epochs`` (L-BFGS iterations or Adam steps)."""
    if config.style == "mlp" and config.optimizer == "lbfgs":
        return (config.mlp or MLPNet()).epochs
    return config.epochs


def _fit_lbfgs(params: list, objective, iterations: int, tuner: ThreadTuner) -> torch.Tensor:
    """Minimise ``objective()`` over ``params`` with scipy's L-BFGS-B, gradients by torch
    autograd. (torch.optim would do as well, but its first optimizer imports torch._dynamo:
    ~1 s of a 7 s ``kgrl train`` here.) Weights are float32, L-BFGS-B's vector float64."""
    from scipy.optimize import minimize

    sizes = [p.numel() for p in params]

    def load(v: np.ndarray) -> None:
        with torch.no_grad():
            for p, chunk in zip(params, torch.split(torch.as_tensor(v, dtype=torch.float32), sizes)):
                p.copy_(chunk.view_as(p))

    def loss_and_grads():
        loss = objective()
        return loss, torch.autograd.grad(loss, params)

    def value_and_grad(v: np.ndarray):
        load(v)
        loss, grads = tuner(loss_and_grads)
        return float(loss.detach()), np.concatenate([g.reshape(-1).double().numpy() for g in grads])

    v0 = np.concatenate([p.detach().reshape(-1).double().numpy() for p in params])
    res = minimize(
        value_and_grad,
        v0,
        jac=True,
        method="L-BFGS-B",
        options={"maxiter": iterations, "maxcor": 20, "ftol": 0.0, "gtol": 0.0},
    )
    load(res.x)
    with torch.no_grad():
        return objective()


def predict(net: nn.Module, pos: np.ndarray, task_config: TaskConfig) -> np.ndarray:
    """Actions in units ``(n, 2)`` of the network at ``pos (n, 2)``, computed in float64.

    Why float64: in float32 a row's result depends on the batch's size (BLAS blocks the
    product by it), and a drawing feeds each action back into the next position, so a pen
    drew another path alone (on the arm) than among the pen-down candidates it was chosen
    from (docs/experiments.md, "Sharp tips: the credit horizon", measured). In float64 a row alone and in
    a batch of 600 still differ, by up to 2e-14 units (the phase network of a 2,000-unit word,
    measured).

    A batch of at least :data:`PARALLEL_ROWS` rows runs on :func:`kgrl.learn.threads.free_cores`
    torch threads (the cores no other job is running on), a smaller one on one (the count is restored after): the pen-down
    candidates and the evaluation's starts are hundreds of pens, the arm's closed loop one.
    The threads split the rows, so the numbers are the same for every count (tested)."""
    x = torch.as_tensor(np.asarray(pos), dtype=torch.float64)
    threads = torch.get_num_threads()
    want = free_cores() if len(x) >= PARALLEL_ROWS else 1
    try:
        if want != threads:
            torch.set_num_threads(want)
        with torch.no_grad():
            out = _float64(net)(x).numpy()
    finally:
        if want != threads:
            torch.set_num_threads(threads)
    return out * task_config.max_step


PARALLEL_ROWS = 256
"""Rows from which :func:`predict` uses more than one thread: below ~200 rows a second
thread costs more than it saves (docs/experiments.md, "Inference on both cores")."""


def _float64(net: nn.Module) -> nn.Module:
    """A float64 copy of ``net`` for inference, kept on it and made again when its weights
    change (their tensors' version counters)."""
    import copy

    key = tuple((p.data_ptr(), p._version) for p in net.parameters())
    cached = net.__dict__.get("_f64")
    if cached is None or cached[0] != key:
        net.__dict__.pop("_f64", None)  # not copied into the twin
        twin = copy.deepcopy(net).double().eval()
        net.__dict__["_f64"] = cached = (key, twin)
    return cached[1]


def as_policy(net: nn.Module, task_config: TaskConfig, length: float = 0.0):
    """``policy(pos) -> actions`` in units, for :func:`kgrl.task.core.rollout`.

    ``length > 0`` reads the network as a direction and steps ``length`` units along it —
    how the sampled policy it was cloned from is read (:meth:`PolicyReader.read`); a
    regression towards the mean otherwise shortens the actions where directions change
    quickly, and the pen slows down."""
    if length <= 0:
        return lambda pos: predict(net, pos, task_config)

    def policy(pos):
        a = predict(net, pos, task_config)
        n = np.linalg.norm(a, axis=1, keepdims=True)
        return np.where(n > 1e-9, a * (length / np.maximum(n, 1e-9)), a)

    return policy


class PhaseNetPolicy:
    """A network over (position, phase) with the knowledge's tracker
    (:class:`kgrl.knowledge.phase.PhaseMap`): ``act(phase, pos, prev, walked) -> (actions,
    phase', walked')`` in units, and :meth:`tracked` for a drawing
    (:class:`kgrl.learn.reader.Tracked`)."""

    def __init__(self, net: nn.Module, pmap, task_config: TaskConfig, length: float = 0.0):
        self.net, self.pmap, self.task_config, self.length = net, pmap, task_config, length

    def act(
        self, phase: np.ndarray, pos: np.ndarray, prev: np.ndarray | None, walked: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        new, _, walked = self.pmap.track(phase, pos, prev, walked)
        x = np.column_stack([np.asarray(pos, dtype=np.float64).reshape(-1, 2), phase_feature(new, self.pmap.n_stages)])
        a = predict(self.net, x, self.task_config)
        if self.length > 0:
            n = np.linalg.norm(a, axis=1, keepdims=True)
            a = np.where(n > 1e-9, a * (self.length / np.maximum(n, 1e-9)), a)
        return a, new, walked

    def tracked(self, phase0=None):
        from kgrl.learn.reader import Tracked

        return Tracked(self, phase0)


def save_network(net: nn.Module, config: BCConfig, path: str | Path) -> None:
    """``path`` (.pt: a state_dict) and ``path.json`` (the config that rebuilds it)."""
    import io

    buf = io.BytesIO()
    torch.save(net.state_dict(), buf)
    atomic_write_bytes(path, buf.getvalue())
    meta = {"version": VERSION, **asdict(config)}
    if getattr(net, "n_phase", 0):
        meta["input"] = "position+phase"
    atomic_write_json(Path(str(path) + ".json"), meta)


def network_config(d, source: str) -> dict:
    """A network's ``.json`` config of any version in today's layout (version 1: the flat
    BC fields, :func:`kgrl.migrations.bc_v1_to_v2`)."""
    from kgrl.migrations import bc_v1_to_v2

    if not isinstance(d, dict):
        raise ConfigError(f"{source}: expected an object, got {type(d).__name__}")
    v = d.pop("version", 1)
    if not isinstance(v, int) or isinstance(v, bool) or not 1 <= v <= VERSION:
        raise ConfigError(f"{source}: network config version {v!r} is not one this kgrl reads (1..{VERSION})")
    return bc_v1_to_v2(d) if v == 1 else d


def load_network(path: str | Path, task_config: TaskConfig) -> tuple[nn.Module, BCConfig]:
    """Rebuild a saved network; weights are read with ``weights_only=True``.

    Raises:
        RunFolderError: naming the file when the weights or their ``.json`` config are
            missing, corrupt, or do not fit the network the config describes.
    """
    from kgrl.config import dataclass_from_dict
    from kgrl.io import read_json

    path = Path(path)
    meta = Path(str(path) + ".json")
    if not path.exists() or not meta.exists():
        raise RunFolderError(
            f"{path}: missing network weights or its .json config "
            f"(a `kgrl train` run folder holds bc_<style>.pt and .pt.json)"
        )
    try:
        d = read_json(meta)
        phase = isinstance(d, dict) and d.pop("input", "position") == "position+phase"
        cfg = dataclass_from_dict(BCConfig, network_config(d, str(meta)), str(meta))
        net = make_network(cfg, task_config, phase=phase)
    except ConfigError as exc:
        raise RunFolderError(f"{meta}: {exc}") from None
    try:
        state = torch.load(path, weights_only=True, map_location="cpu")
    except Exception as exc:  # UnpicklingError, RuntimeError, EOFError, zip errors, ...
        raise RunFolderError(
            f"{path}: not readable torch weights ({type(exc).__name__}: {str(exc).splitlines()[0] if str(exc) else ''})"
        ) from None
    if not isinstance(state, dict):
        raise RunFolderError(f"{path}: expected a state_dict, got {type(state).__name__}")
    try:
        net.load_state_dict(state)
    except (RuntimeError, ValueError, TypeError) as exc:
        raise RunFolderError(f"{path}: weights do not fit a {cfg.style} network ({str(exc).splitlines()[0]})") from None
    net.eval()
    return net, cfg


__all__ = [
    "BCConfig",
    "MLPPolicy",
    "FourierPolicy",
    "RBFPolicy",
    "STYLES",
    "make_network",
    "train_bc",
    "predict",
    "as_policy",
    "save_network",
    "load_network",
    "training_data",
    "PhaseNetPolicy",
    "PhaseFourierPolicy",
    "fit_iterations",
]
