"""The stages of one training run (:func:`train`), in the run folder :class:`kgrl.experiments.run.Run`
keeps: the knowledge policy and its pen-down point, sampled RL with its per-iteration book
(history, records, resume state), ``policy.npz``, behaviour cloning while the figures are
drawn on the other core, ``metrics.json`` last. The run folder's files are listed in
:mod:`kgrl.experiments.run`.
"""

from __future__ import annotations

import logging
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from kgrl.errors import ConfigError, RunFolderError
from kgrl.experiments.background import import_in_background, in_background
from kgrl.experiments.folder import digest
from kgrl.experiments.run import SAVE_EVERY_S, STATE_FILE, Run, RunConfig
from kgrl.io import atomic_write_json, atomic_write_npz
from kgrl.learn import repair
from kgrl.learn.reader import FieldPolicy, PhaseFieldPolicy
from kgrl.learn.rl_config import StateChoice
from kgrl.learn.sampled_rl import SampledRL
from kgrl.task import demo_stats
from kgrl.task.evaluate import choose_pen_down, choose_stop, drawn_metrics, evaluate_policy, mean_return
from kgrl.task.evaluate import public as _clean
from kgrl.task.line import lead_in, stroke_shape, wobble
from kgrl.task.scoring import reference_score

log = logging.getLogger(__name__)


@dataclass
class Learned:
    """The sampled policy a run learned (RL) or the knowledge policy (``method="knowledge"``)."""

    points: np.ndarray  # (n, 2) sample states, units
    stage: np.ndarray  # (n,) their stages
    actions: np.ndarray  # (n, 2)
    Q: np.ndarray  # (n,)
    reader: object  # reads the actions between the states
    policy: object  # the field policy over them
    pen: np.ndarray  # its learned pen-down point
    lib_a: np.ndarray | None = None  # experience libraries (RL only)
    lib_v: np.ndarray | None = None
    history: list = field(default_factory=list)  # per iteration: stats and the mean return
    records: dict = field(default_factory=dict)  # full evaluations at ``record_at``
    rl_time: float = 0.0


class _Book:
    """Books each RL iteration once its evaluation is in: the history, the record
    evaluations at ``record_at`` (with their paths) and the resume state, saved every
    :data:`SAVE_EVERY_S` s, at every record and after the last iteration."""

    def __init__(self, run: Run, history: list, records: dict, elapsed: float, t_start: float, bar):
        self.run, self.history, self.records = run, history, records
        self.elapsed, self.t_start, self.bar = elapsed, t_start, bar
        cfg = run.cfg
        self.record_at = sorted({int(i) for i in cfg.record_at if 1 <= int(i) <= cfg.rl.iterations})
        self.last_save = time.perf_counter()

    def __call__(self, stats: dict, policy, st: dict, curve) -> None:
        run, cfg = self.run, self.run.cfg
        it = stats["iteration"]
        stats["mean_return"] = curve.result() if curve is not None else None  # between the curve's points
        self.history.append(stats)
        if it in self.record_at:
            ev = evaluate_policy(run.task, policy, run.know.start, cfg.eval, keep_paths=True)
            # not compressed: zlib cost more time on the RL's thread than the size it saved
            # (docs/experiments.md, "Where a word's seconds go")
            atomic_write_npz(
                run.out / "records" / f"iter_{it:03d}.npz",
                {
                    "paths": ev["_paths"].astype(np.float32),
                    "start_path": ev["_start_path"],
                    "actions": st["arrays"]["a"],
                    "points": st["arrays"]["points"],
                },
                compress=False,
            )
            self.records[str(it)] = _clean(ev)
        if self.bar is not None:  # an iteration booked: its evaluation is in
            if stats["mean_return"] is not None:  # between the curve's points the last one stays
                self.bar.set_postfix(mean_return=f"{stats['mean_return']:.0f}", refresh=False)
            self.bar.update(1)
        now = time.perf_counter()
        if it < cfg.rl.iterations and it not in self.record_at and now - self.last_save < SAVE_EVERY_S:
            return
        self.last_save = now
        run.save_state(
            st["arrays"],
            {
                "iteration": it,
                "rng": st["rng"],
                "history": self.history,
                "records": self.records,
                "elapsed_s": self.elapsed + time.perf_counter() - self.t_start,
            },
        )


def state_message(choice: StateChoice) -> str:
    """The line ``kgrl train`` prints for the state rule's ``choice``
    (:func:`kgrl.learn.rl_config.choose_state`): the state, and why, and its γ1."""
    back = choice.closest_return  # measured wherever a branch below reads it
    where = (
        "the demonstrations' mean never comes back to itself"
        if back is None
        else f"the demonstrations' mean comes back within {back:.1f} units of itself"
    )
    why = []
    if choice.naive:
        why.append("auto: the naive learner has no stages")
    elif choice.given == "auto" and choice.auto_distance:
        why.append(f"auto: {where}; the phase below {choice.auto_distance:g}")
    elif choice.loop_distance is not None:
        why.append(("auto; " if choice.given == "auto" else "") + where)
    if choice.loop_distance is not None:
        loop = back is not None and back < choice.loop_distance
        why.append(
            f"γ1 {choice.gamma1:g}: "
            + ("it crosses itself" if loop else "it does not cross itself")
            + f" (below {choice.loop_distance:g})"
        )
    else:
        why.append(f"γ1 {choice.gamma1:g}")
    return f"state {choice.state!r} ({'; '.join(why)})"


def _bar(cfg: RunConfig, done: int):
    """The RL's progress bar, advanced as each iteration is booked (:class:`_Book`)."""
    from kgrl.progress import progress_bar

    return progress_bar(desc=f"{cfg.method} RL", unit="it", initial=done, total=cfg.rl.iterations)


def _learn(run: Run, k: Learned, prev: dict, pen_steps: dict, progress: bool) -> Learned:
    """Sampled RL from the knowledge policy ``k`` (resumed from ``prev``), its pen-down point;
    the knowledge policy itself for ``method="knowledge"``."""
    cfg, task, know = run.cfg, run.task, run.know
    t_start = time.perf_counter()
    elapsed = prev.get("elapsed_s", 0.0)
    if cfg.method == "knowledge":
        k.rl_time = elapsed + time.perf_counter() - t_start
        return k
    rl = SampledRL(task, know, cfg.rl, cfg.cone, pmap=getattr(k.reader, "pmap", None), choice=run.choice)
    if prev:
        try:
            rl.load_state(prev["arrays"], prev["iteration"], prev["rng"])
        except ConfigError as exc:
            raise RunFolderError(f"{run.out / STATE_FILE}: {exc}") from None
        log.info(f"resuming {run.out} after iteration {rl.iteration}")
    bar = _bar(cfg, rl.iteration) if progress else None
    book = _Book(run, prev.get("history", []), prev.get("records", {}), elapsed, t_start, bar)
    # Iteration i's curve point (600 episodes, compiled, GIL released) is computed on the
    # second core while iteration i+1 runs here; the results are those of doing it inline.
    try:
        every = cfg.eval.curve_every
        with ThreadPoolExecutor(max_workers=1) as pool:
            pending = None
            for _ in range(rl.iteration, cfg.rl.iterations):
                stats = rl.step()
                stats["iteration"] = it = rl.iteration
                if pending:
                    book(*pending)
                st = rl.state()
                st["arrays"] = {key: v.copy() for key, v in st["arrays"].items()}  # a snapshot
                point = it % every == 0 or it in book.record_at or it == cfg.rl.iterations
                curve = pool.submit(mean_return, task, rl.policy, cfg.eval) if point else None
                pending = (stats, rl.policy, st, curve)
            if pending:
                book(*pending)
    finally:
        if bar is not None:
            bar.close()
    sampled = type(k.policy)
    policy = sampled(rl.reader, rl.a, cfg.rl.action_length)
    pen, pen_steps["pen_down"] = choose_pen_down(task, policy, know.start, cfg.eval)
    pen_steps["rl"] = int(sum(h.get("pen_steps", 0) for h in book.history))
    return Learned(
        rl.points,
        rl.stage,
        rl.a,
        rl.Q,
        rl.reader,
        policy,
        pen,
        rl.lib_a,
        rl.lib_v,
        book.history,
        book.records,
        elapsed + time.perf_counter() - t_start,
    )


def _clone(
    run: Run, s: Learned, pmap, bc, pen_steps: dict, teacher: np.ndarray, files: dict
) -> tuple[dict, dict, float]:
    """Behaviour cloning into every style of ``bc_styles`` (refitted on its own drawing while
    it does not follow ``teacher``, the sampled policy's drawing: :mod:`kgrl.learn.repair`):
    each network saved (its digest in ``files``), its pen-down point chosen and evaluated;
    returns ``(per style results, per style paths, seconds)``."""
    cfg, task, know = run.cfg, run.task, run.know
    L = cfg.rl.action_length
    t_bc = time.perf_counter()
    styles, paths = {}, {}
    for style in cfg.bc_styles:
        bcfg = cfg.bc.for_style(style, cfg.seed)

        def make_policy(net):
            return bc.PhaseNetPolicy(net, pmap, cfg.task, L) if pmap is not None else bc.as_policy(net, cfg.task, L)

        student = repair.Student(bcfg, cfg.task, make_policy)
        net, fit, policy, pen, pen_steps[f"pen_down_bc_{style}"], drawn = repair.clone(
            bc, task, s, student, cfg.eval, know.start, teacher
        )
        bc.save_network(net, bcfg, run.out / f"bc_{style}.pt")
        files[f"bc_{style}.pt"] = digest(run.out / f"bc_{style}.pt")
        ev = evaluate_policy(task, policy, know.start, cfg.eval, keep_paths=True, pen_down=pen, drawn=drawn)
        _stop_and_drawing(ev, task, policy, know, cfg.eval)
        if drawn is None:  # with refits the stop reads their drawing, already counted
            pen_steps[f"stop_bc_{style}"] = len(ev["_start_path"]) - 1
        paths[style] = (ev["_paths"], ev["_start_path"], ev["_drawn_path"])
        styles[style] = {"fit": fit, **_clean(ev)}
    return styles, paths, time.perf_counter() - t_bc


def _teacher(task, final: dict, line) -> np.ndarray:
    """The sampled policy's drawing the networks are to follow (:mod:`kgrl.learn.repair`): its
    episode from its pen-down point to its stop, from where it reaches the line with
    ``line.trim`` — the approach from a pen-down point off the stroke is not drawn, and a
    network that comes to the stroke its own way still follows (the signature's cross: an
    80-unit approach that no network retraced cost three refits)."""
    path = final["_start_path"][: final["stop_step"] + 1]
    return path[lead_in(task, path) :] if line.trim else path


def _stop_and_drawing(ev: dict, task, policy, know, config) -> None:
    """Learn where the pen lifts from the evaluation ``ev``'s drawing from the learned
    pen-down point (:func:`kgrl.task.line.choose_stop`: the policy's own path and rewards),
    and add what the arm will draw of it: ``stop_step`` and ``drawn``
    (:func:`kgrl.task.evaluate.drawn_metrics`)."""
    shape = stroke_shape(know.stages.mean_traj, know.stages.cyclic, config.line)
    ev["stop_step"] = choose_stop(task, ev["_start_path"], shape.closed, config.line)
    drawn = drawn_metrics(task, policy, np.asarray(ev["start"]), ev["stop_step"], shape, config)
    ev["_drawn_path"] = drawn.pop("_path")
    ev["drawn"] = drawn


def _figures(run: Run, s: Learned, knowledge_mean: float, ref: float):
    """The figures' job (Figures 7, 9, 10, then 8 once the BC results are received)."""
    cfg, task, outp = run.cfg, run.task, run.out

    def figures(receive):
        from kgrl.experiments import plots  # matplotlib: only where the figures are drawn

        plots.plot_records(task, outp, s.records, f"{cfg.method}: policy trajectories", outp / "fig7_trajectories.png")
        plots.plot_reward_curve(s.history, knowledge_mean, ref, outp / "fig9_reward_curve.png", cfg.method)
        plots.plot_quiver(task, s.points, s.actions, outp / "fig10_policy.png", f"{cfg.method}: sampled policy")
        paths, styles = receive()  # the BC results, once they are in
        plots.plot_bc(task, paths, styles, outp / "fig8_bc.png", cfg.method)

    return figures


@dataclass(frozen=True)
class _Outcome:
    """What the stages of :func:`train` produced, as ``metrics.json`` reports it."""

    learned: Learned  # the sampled policy (the knowledge policy for ``method="knowledge"``)
    final: dict  # its evaluation from its pen-down point, with its stop and drawing
    knowledge_only: dict  # the knowledge policy's evaluation
    bc_styles: dict  # per BC style: its fit and evaluation
    bc_time: float  # seconds of behaviour cloning
    env_steps: dict  # environment steps, by what took them
    reference: float  # the reference score (tracing the standard trajectory)
    files: dict  # the digests of the run's learned files


def _knowledge(run: Run) -> tuple[Learned, dict, object, dict]:
    """The knowledge policy (experiment 5's sampled policy) with its pen-down point; returns
    ``(policy, its evaluation, its phase tracker or None, env steps so far)``. The evaluation
    is that of the whole canvas, with paths for ``method="knowledge"`` (it is that run's
    final); the env steps are those of the registration and of the pen-down search."""
    cfg, task, know = run.cfg, run.task, run.know
    points, stage, k_actions, reader, pmap = run.knowledge_policy()
    sampled = PhaseFieldPolicy if pmap is not None else FieldPolicy
    k_policy = sampled(reader, k_actions, cfg.rl.action_length)
    k_pen, k_pen_steps = choose_pen_down(task, k_policy, know.start, cfg.eval)
    k_eval = evaluate_policy(
        task, k_policy, know.start, cfg.eval, pen_down=k_pen, keep_paths=cfg.method == "knowledge"
    )  # it is that run's final
    pen_steps = {"pen_down_knowledge": k_pen_steps}  # environment steps, by what took them
    if run.registration is not None:  # the demonstrations' placement (kgrl.learn.register)
        pen_steps = {"register": int(run.registration["env_steps"]), **pen_steps}
    k = Learned(points, stage, k_actions, np.zeros(len(points)), reader, k_policy, k_pen)
    return k, k_eval, pmap, pen_steps


def _final(run: Run, k: Learned, k_eval: dict, s: Learned) -> dict:
    """The learned policy's evaluation from its pen-down point, with its stop and drawing
    (:func:`_stop_and_drawing`); for ``method="knowledge"`` the knowledge policy's ``k_eval``
    (completed in place)."""
    cfg, task, know = run.cfg, run.task, run.know
    knowledge = cfg.method == "knowledge"
    final = (
        k_eval if knowledge else evaluate_policy(task, s.policy, know.start, cfg.eval, keep_paths=True, pen_down=s.pen)
    )
    _stop_and_drawing(final, task, k.policy if knowledge else s.policy, know, cfg.eval)
    return final


def _save_policy(run: Run, s: Learned) -> str:
    """``policy.npz``: the sampled states, their actions, values, stages, the state and the
    pen-down point (and the experience libraries of an RL run); returns its digest."""
    arrays = {
        "points": s.points,
        "actions": s.actions,
        "Q": s.Q,
        "stage": s.stage,
        "state": np.array(run.choice.state),
        "pen_down": np.asarray(s.pen, dtype=np.float64),
    }
    if s.lib_a is not None:
        arrays.update(lib_a=s.lib_a, lib_v=s.lib_v)
    atomic_write_npz(run.out / "policy.npz", arrays)
    return digest(run.out / "policy.npz")


def _save_bc_paths(run: Run, bc_paths: dict, final: dict) -> None:
    """``bc_paths.npz``: per BC style its episode from its pen-down point (``<style>``) and
    what the arm draws of it (``drawn_<style>``), and what it draws of the sampled policy
    (``drawn_sampled``)."""
    drawings = {f"drawn_{style}": dp for style, (_, _, dp) in bc_paths.items()}
    atomic_write_npz(
        run.out / "bc_paths.npz",
        {**{style: sp for style, (_, sp, _) in bc_paths.items()}, **drawings, "drawn_sampled": final["_drawn_path"]},
    )


def _metrics(run: Run, o: _Outcome) -> dict:
    """``metrics.json``'s content but the timings."""
    cfg, task, know, s, pen_steps = run.cfg, run.task, run.know, o.learned, o.env_steps
    return {
        "method": cfg.method,
        "seed": cfg.seed,
        "reference_score": o.reference,
        "demos": {
            **{key: v for key, v in demo_stats(task, run.demos).items() if key.startswith("mean")},
            "wobble": float(np.nanmedian([wobble(d) for d in run.demos])),  # the hand's, by the drawings' measure
        },
        "final": _clean(o.final),
        "bc": {"style": cfg.bc_styles[0], **o.bc_styles[cfg.bc_styles[0]]},
        "bc_styles": o.bc_styles,
        "knowledge_only": o.knowledge_only,
        "history": s.history,
        "records": s.records,
        "wall_time_s": s.rl_time + o.bc_time,
        "rl_time_s": s.rl_time,
        "bc_time_s": o.bc_time,
        "n_samples": int(len(s.points)),
        "n_refined": int(len(s.points) - len(know.points)),
        "n_stages": know.stages.n,
        "state": run.choice.state,
        "state_choice": run.choice.to_dict(),
        "env_steps": {**pen_steps, "total": int(sum(pen_steps.values()))},
        "task": task.describe(),
        "provenance": run.provenance,
        "warnings": run.warnings,
        "registration": run.registration,
        "files": o.files,
    }


def train(out: str | Path, config: RunConfig | None = None, resume: bool = False, progress: bool = True) -> dict:
    """Run (or resume) a whole experiment; returns ``metrics.json``'s content.

    The stages: the run folder and its knowledge (:class:`Run`), the knowledge policy and its
    pen-down point (:func:`_knowledge`), sampled RL (:func:`_learn`), ``policy.npz``,
    behaviour cloning (:func:`_clone`) while the figures are drawn on the other core,
    ``metrics.json`` last. Progress lines (the state chosen, a resume) go to this module's
    logger (:mod:`kgrl.messages`).

    Args:
        config: the run's configuration (None: the defaults for a new run, the run's own
            ``config.json`` on resume). On resume a given config must equal the saved one.
        resume: continue the run in ``out`` from its last completed iteration.
        progress: a bar over the RL iterations.
    """
    t_call = time.perf_counter()
    run = Run(out, config, resume)
    # torch (~2 s of CPU) after the registration, whose CMA-ES waits for cma: during the RL
    torch_bc = import_in_background("kgrl.learn.bc")
    log.info(state_message(run.choice))
    k, k_eval, pmap, pen_steps = _knowledge(run)
    knowledge_only = _clean(k_eval)  # before the knowledge run's final gets its stop and drawing
    prev = run.load_state() or {}
    setup_time = time.perf_counter() - t_call
    s = _learn(run, k, prev, pen_steps, progress)
    final = _final(run, k, k_eval, s)
    pen_steps["stop"] = len(final["_start_path"]) - 1
    ref = reference_score(run.task)
    files = {"policy.npz": _save_policy(run, s)}  # a folder mixed from two runs is refused
    bc = torch_bc()  # imported by now (joined before the fork below: no thread alive in it)
    figures_done = in_background(_figures(run, s, knowledge_only["mean_return"], ref))  # on the other core
    teacher = _teacher(run.task, final, run.cfg.eval.line)
    bc_styles, bc_paths, bc_time = _clone(run, s, pmap, bc, pen_steps, teacher, files)
    _save_bc_paths(run, bc_paths, final)
    metrics = _metrics(run, _Outcome(s, final, knowledge_only, bc_styles, bc_time, pen_steps, ref, files))
    t_fig = time.perf_counter()
    figures_done((bc_paths, bc_styles))  # Figure 8, then wait for the figures
    metrics["timings_s"] = {
        "setup": setup_time,
        "rl": s.rl_time,
        "bc": bc_time,
        "figures": time.perf_counter() - t_fig,
        "total": time.perf_counter() - t_call,
    }
    atomic_write_json(run.out / "metrics.json", metrics)
    return metrics


__all__ = ["train", "Learned"]
