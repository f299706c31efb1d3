r"""Reinforcement learning on sampled states, guided by human skill knowledge (paper §4.2).

Every sample point :math:`s` holds a deterministic action :math:`a^s`, an action value
:math:`Q_s` and an experience-strategy library :math:`L^s` of at most ``library_size``
(action, value) pairs. One *iteration*, for all active sample points at once:

1. **explore**: ``n_cone`` constrained random actions in the cone around :math:`a_{know}`
   (§3.2, eq. 7–9); ``n_local`` minor local explorations, each a small perturbation of one
   of the library's best entries (or of :math:`a^s` while the library has fewer); and the
   current action itself (to evaluate it).
2. **roll out** every candidate in the batch core, each with its own one-time memory: the
   candidate action from the sample point, then the current sampled policy (read with
   :class:`kgrl.learn.reader.PolicyReader`), for at most ``max_steps`` steps. A rollout stops as
   soon as it stands in the Voronoi cell of a sample point :math:`s'` whose stage lies
   1..``stage_window`` stages ahead (cyclic for a closed stroke), after :math:`\tau` steps.
3. **return** (eq. 10): :math:`G = \sum_{t=1}^{\tau}\gamma_1^{t-1}R_t + \gamma_2\gamma_1^{\tau}
   Q_{s'}` if it got there, else :math:`-R_{punish}`. The paper writes
   :math:`\gamma_2 Q_{s'}`; without the elapsed-time factor :math:`\gamma_1^\tau` zigzagging
   inside the line pays (it earns the same cells while the discount no longer shrinks the
   bootstrap) and Q inflates, so ``bootstrap="elapsed"`` is the
   default and ``"paper"`` the literal reading. With ``skip_delay`` (phase state) the
   elapsed time is at least the mean's length the rollout passed over (:meth:`SampledRL._delay`).
4. **update**: :math:`a_{dom}` = the best candidate; :math:`a^s \leftarrow (1-\alpha_a)a^s +
   \alpha_a a_{dom}` (eq. 11), renormalised to ``action_length``;
   :math:`Q_s \leftarrow (1-\alpha_Q)Q_s + \alpha_Q G_{dom}` (``q_target``); the library
   (eq. 12): a local exploration blends its parent entry's value towards what it earned, and
   its action towards the explored one if that earned more; then the library keeps the best
   ``library_size`` of itself ∪ this iteration's unpunished candidates. With ``rescue``
   (phase state, our addition) a state none of whose candidates reached a later stage
   takes its knowledge action again: where the learned actions of neighbouring states
   have come to turn the pen in a circle, every candidate (one action, then the current
   policy) falls back into the circle and is punished, so eq. 11 alone never leaves it.

Near-demonstration regions are learned first (Figure 6): a point becomes active at
iteration ``curriculum_iters · rank / n``, ``rank`` its distance rank to the demonstrations.

**Refinement** (our addition, guided only): ``refinements`` times in a run new sample points
are added where the current drawing goes (:meth:`SampledRL.refine`). The sampled states lie
6–8 units apart and the line is ±3 wide; between them the policy is an average of actions
learned for other positions, and the drawing drifts off the line wherever they disagree
(stage boundaries, corners). Points on the drawing itself get actions learned for exactly
where the pen is. ``refinements = 0`` keeps the paper's fixed set of sampled states.

**Naive** variant (experiment 2) keeps the demonstration-density sampled states (as the
paper's experiment 2 does) and removes every other use of knowledge: actions start in uniformly
random directions, explorations are uniform over all directions (lengths as the cone's),
all points are active from the start, and there is no stage rule — every rollout runs
``max_steps`` steps and bootstraps on the Q of the sample point where it ends
(:math:`\gamma_2\gamma_1^{\tau}Q`), with no punishment. The machinery is otherwise identical.
"""

from __future__ import annotations

from dataclasses import asdict

import numpy as np
from scipy.spatial import cKDTree

from kgrl.errors import ConfigError
from kgrl.knowledge.cones import ConeConfig, cone_actions, rotate, unit
from kgrl.knowledge.extract import Knowledge
from kgrl.learn.history import painted_before
from kgrl.learn.kernels import Lookup, Rollouts, explore, explore_phase, run_split
from kgrl.learn.reader import FieldPolicy, PhaseFieldPolicy, PolicyReader
from kgrl.learn.rl_config import STATES, RLConfig, StateChoice, choose_state
from kgrl.learn.states import make_reader, off_the_phase_states, off_the_states, phase_map, sample_states
from kgrl.task import Task
from kgrl.task.core import BatchCore, rollout


class SampledRL:
    """The state of a sampled-state RL run and its iteration (see module doc).

    Attributes:
        a: ``(n, 2)`` deterministic action per sample point, units.
        Q: ``(n,)`` action values.
        lib_a, lib_v: ``(n, N_L, 2)`` library actions and ``(n, N_L)`` values (-inf = empty).
        iteration: completed iterations.
    """

    def __init__(
        self,
        task: Task,
        know: Knowledge,
        config: RLConfig = RLConfig(),
        cone: ConeConfig = ConeConfig(),
        pmap=None,
        choice: StateChoice | None = None,
    ):
        """``choice``: the state the rule picked for this knowledge (:func:`choose_state`;
        made here when None). ``pmap``: its phase tracker (:func:`phase_map`), when the caller
        has built it already (a run's knowledge policy has one); else built here."""
        self.choice = choice or choose_state(config, know)
        self.task, self.know, self.cfg, self.cone = task, know, config, cone
        self.gamma1 = self.choice.gamma1  # γ1 of the state the run learns with
        self.rng = np.random.default_rng(config.seed)
        if pmap is not None and not self.choice.phase:
            raise ConfigError(f"a phase tracker was given, and the state is {self.choice.state!r}", field="state")
        if pmap is None and self.choice.phase:
            pmap = phase_map(know, task.config, config.phase)
        self.pmap = pmap
        self.points, self.stage = sample_states(know, self.pmap, config)
        self.n_first = len(self.points)  # the knowledge's states; refinement's come after
        self.primary = np.arange(len(self.points)) < len(know.points)
        n = len(self.points)
        self.reader = make_reader(self.points, self.stage, self.primary, self.pmap, task.config, config)
        self.a_know = know.knowledge_action(self.points, self.rng, self.stage)
        if config.guided:
            self.a = self._renorm(self.a_know)
            dist, _ = cKDTree(np.concatenate(list(know.aligned))).query(self.points)
            rank = np.argsort(np.argsort(dist, kind="stable"), kind="stable")
            self.active_from = (config.curriculum_iters * rank) // n
        else:
            ang = self.rng.uniform(0, 2 * np.pi, n)
            self.a = self._renorm(np.stack([np.cos(ang), np.sin(ang)], 1))
            self.active_from = np.zeros(n, dtype=np.int64)
        self.Q = np.zeros(n)
        self.lib_a = np.zeros((n, config.library_size, 2))
        self.lib_v = np.full((n, config.library_size), -np.inf)
        self.iteration = 0
        self.last_stats: dict = {}
        self._field, self._field_of = None, None
        self._painted = None  # (S, memory) what the drawing painted before each stage
        self._drawn, self._drawn_steps = None, 0  # this iteration's drawing (_drawing)

    def _renorm(self, a: np.ndarray) -> np.ndarray:
        L = self.cfg.action_length
        return L * unit(a) if L > 0 else a

    @property
    def policy(self) -> FieldPolicy:
        """The current sampled policy, ``policy(pos (m, 2)) -> actions (m, 2)``.

        Read with :class:`PolicyReader`, renormalised to ``action_length`` when set; the
        reading of every lookup cell is computed once per change of :attr:`a`."""
        if self._field is None or self._field_of is not self.a:
            cls = PhaseFieldPolicy if self.pmap is not None else FieldPolicy
            self._field = cls(self.reader, self.a, self.cfg.action_length)
            self._field_of = self.a
        return self._field

    # -- one iteration -------------------------------------------------------------------
    def candidates(self, ia: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """First actions ``(m, R, 2)`` of the rollouts of active points ``ia``:
        [current, cone × n_cone, local × n_local], and the library entry each local
        exploration perturbs (``(m, n_local)``, -1 = the current action)."""
        cfg, rng, m = self.cfg, self.rng, len(ia)
        cur = self.a[ia][:, None]
        if cfg.guided:
            anchor = (
                self.know.knowledge_action(self.points[ia], rng, self.stage[ia])
                if cfg.resample_knowledge
                else self.a_know[ia]
            )
            cone = cone_actions(anchor, cfg.n_cone, rng, self.cone)
        else:
            ang = rng.uniform(0, 2 * np.pi, (m, cfg.n_cone))
            length = rng.uniform(self.cone.abs_min, self.cone.abs_max, (m, cfg.n_cone))
            cone = length[..., None] * np.stack([np.cos(ang), np.sin(ang)], -1)
        order = np.argsort(-self.lib_v[ia], axis=1)[:, : cfg.n_local]  # best entries first
        parent = np.full((m, cfg.n_local), -1)
        k = min(cfg.n_local, cfg.library_size)
        filled = np.isfinite(np.take_along_axis(self.lib_v[ia], order[:, :k], 1))
        parent[:, :k] = np.where(filled, order[:, :k], -1)
        base = np.where((parent >= 0)[..., None], self.lib_a[ia[:, None], np.maximum(parent, 0)], cur)
        turn = rng.normal(0.0, cfg.local_angle, (m, cfg.n_local))
        length = np.linalg.norm(base, axis=-1) + rng.normal(0.0, cfg.local_length, (m, cfg.n_local))
        length = np.clip(length, self.cone.abs_min, self.task.config.max_step)
        local = length[..., None] * unit(rotate(base, turn))
        return np.concatenate([cur, cone, local], axis=1), parent

    def rollouts(self, ia: np.ndarray, first: np.ndarray) -> dict:
        """Roll out ``first (m, R, 2)`` from the sample points ``ia``.

        Returns:
            ``G (m, R)`` (eq. 10); ``success``, ``punished`` (no later stage reached, and not
            an open stroke's last stage: ``G`` is ``-r_punish``), ``tau`` (steps taken) and
            ``hit`` (the sample point whose later stage ended the rollout, -1 if none) of each
            rollout, ``(m, R)``; ``pen_steps``.
        """
        cfg = self.cfg
        m, R = first.shape[:2]
        core, ro = self._start_rollouts(ia, first)
        if self.pmap is not None:
            steps = self._rollouts_phase(core, ro)
        elif core.backend == "numba":  # the same rollouts, each run to its end in one kernel
            steps = self._rollouts_kernel(core, ro)
        else:
            steps = self._rollouts_numpy(core, ro)
        tau, hit, terminal = ro.tau, ro.hit, ro.terminal
        if not cfg.guided:
            tau[:] = cfg.max_steps
            hit[:] = self.reader.nearest_sample(core.pos)
        ok = hit >= 0
        G = self._returns(ia, R, ro)
        return {
            "G": G.reshape(m, R),
            "pen_steps": steps,
            "success": ok.reshape(m, R),
            "punished": (~ok & ~terminal).reshape(m, R),
            "tau": tau.reshape(m, R),
            "hit": hit.reshape(m, R),
        }

    def _start_rollouts(self, ia: np.ndarray, first: np.ndarray) -> tuple[BatchCore, Rollouts]:
        """A batch core with a pen per rollout, at its sample point (on this iteration's
        painted canvas, with the painted history), and the rollouts' table
        (:class:`kgrl.learn.kernels.Rollouts`: ``G``, ``tau``, ``hit`` to be written)."""
        know = self.know
        m, R = first.shape[:2]
        M = m * R
        core = BatchCore(self.task, M)
        s0 = np.repeat(self.stage[ia], R)
        memory = None if self._painted is None else core.memory_of(self._painted)[s0]
        core.reset(np.repeat(self.points[ia], R, axis=0), memory)
        terminal = np.zeros(M, dtype=bool)
        if not know.stages.cyclic:  # an open stroke's last stage has no later stage
            terminal = s0 == know.stages.n - 1
        acts = np.ascontiguousarray(first.reshape(M, 2), dtype=np.float64)
        ro = Rollouts(acts, s0, terminal, np.zeros(M), np.zeros(M, dtype=np.int64), np.full(M, -1))
        return core, ro

    def _gamma_powers(self) -> np.ndarray:
        r"""``(max_steps,)`` :math:`\gamma_1^t`, as the kernels read them."""
        return np.array([self.gamma1**t for t in range(self.cfg.max_steps)])

    def _rollouts_kernel(self, core: BatchCore, ro: Rollouts) -> int:
        """:meth:`rollouts` of the position state in the compiled kernel
        (:func:`kgrl.learn.kernels._explore`), each rollout run to its end; returns the
        pen-steps taken."""
        cfg, know, rd = self.cfg, self.know, self.reader
        q, grid = core.kernel_state()
        lookup = Lookup(self.policy.field, rd.nearest, float(rd.res), int(rd.nx), int(rd.ny))
        return run_split(
            explore,
            q,
            lookup,
            ro,
            self.stage,
            self._gamma_powers(),
            cfg.stage_window,
            know.stages.n,
            know.stages.cyclic,
            cfg.guided,
            cfg.max_steps,
            grid,
        )

    def _rollouts_numpy(self, core: BatchCore, ro: Rollouts) -> int:
        """:meth:`rollouts` of the position state stepped together in numpy, all pens a step
        at a time (the kernel's reference, tested equal); returns the pen-steps taken."""
        cfg, know = self.cfg, self.know
        acts, s0, terminal, G, tau, hit = ro
        alive = np.arange(core.n)
        steps = 0
        for t in range(cfg.max_steps):
            pos = core.pos[alive]
            act = acts[alive] if t == 0 else self.policy(pos)
            G[alive] += self.gamma1**t * core.step(act, idx=alive)
            steps += len(alive)
            if not cfg.guided:
                continue
            j = self.reader.nearest_sample(core.pos[alive])
            ahead = know.stages.stage_ahead(s0[alive], self.stage[j])
            done = (ahead >= 1) & (ahead <= cfg.stage_window) & ~terminal[alive]
            tau[alive[done]] = t + 1
            hit[alive[done]] = j[done]
            alive = alive[~done]
            if len(alive) == 0:
                break
        return steps

    def _returns(self, ia: np.ndarray, R: int, ro: Rollouts) -> np.ndarray:
        """Eq. 10 for every rollout: its discounted rewards plus the discounted Q of the later
        stage's state it reached (delayed by :meth:`_delay` with ``bootstrap="elapsed"``),
        else ``-r_punish``; an open stroke's last stage: its plain discounted return."""
        cfg, tau, hit = self.cfg, ro.tau, ro.hit
        ok = hit >= 0
        boot = cfg.gamma2 * self.Q[np.maximum(hit, 0)]
        if cfg.bootstrap == "elapsed":
            boot = boot * self.gamma1 ** self._delay(ia, R, tau, hit)
        # an open stroke's last stage: plain discounted return, no bootstrap, no punishment
        return np.where(ok, ro.G + boot, np.where(ro.terminal, ro.G, -cfg.r_punish))

    def _delay(self, ia: np.ndarray, R: int, tau: np.ndarray, hit: np.ndarray) -> np.ndarray:
        r"""Steps by which eq. 10 delays the later stage's Q: the rollout's :math:`\tau`, or
        with ``skip_delay`` (phase state) :math:`\max(\tau, P / \ell)`, :math:`P` the units of
        the knowledge's mean from the start state to the state reached (:meth:`PhaseMap.arc_at`) and
        :math:`\ell` the action length: a rollout that cut across part of the stroke — the
        way up and down a retraced spike — delays the rest as much as drawing it would have,
        so the cut no longer pays for skipping it (docs/experiments.md, "Cursive")."""
        if self.pmap is None or not self.cfg.phase.skip_delay:
            return tau
        pm = self.pmap
        arc = pm.arc_at(self.stage, self.points)  # each state's place along the mean
        ok = hit >= 0
        P = arc[np.maximum(hit, 0)] - np.repeat(arc[ia], R)
        total = float(pm.stage_len.sum())
        if pm.cyclic:  # the shorter way round: a state reached is ahead, never a turn on
            P = np.mod(P + total / 2, total) - total / 2
        P = np.maximum(P, 0.0)  # a state read a little behind the start: no skip
        length = self.cfg.action_length or self.task.config.max_step
        return np.where(ok, np.maximum(tau, P / length), tau)

    def _rollouts_phase(self, core: BatchCore, ro: Rollouts) -> int:
        """:meth:`rollouts` over the memory state: each rollout starts with its state's phase,
        the tracker follows the pen, and a rollout succeeds when its phase is 1..stage_window
        stages ahead (:func:`kgrl.learn.kernels._explore_phase`; this loop is its numpy
        reference, tested equal); returns the pen-steps taken."""
        cfg, pm, rd = self.cfg, self.pmap, self.reader
        acts, s0, terminal, G, tau, hit = ro
        field = self.policy.field
        w0 = pm.walked_at(s0, core.pos)  # a state is as far into its stage as its position
        if core.backend == "numba":
            q, grid = core.kernel_state()
            gpow = self._gamma_powers()
            return run_split(
                explore_phase, q, field, rd.nearest, pm.tables(), ro, w0, gpow, cfg.stage_window, cfg.max_steps, grid
            )
        alive = np.arange(core.n)
        phase = s0.copy()
        walked = w0
        row = np.zeros(core.n, dtype=np.int64)
        steps = 0
        for t in range(cfg.max_steps):
            act = acts[alive] if t == 0 else field[row[alive]]
            before = core.pos[alive].copy()
            G[alive] += self.gamma1**t * core.step(act, idx=alive)
            steps += len(alive)
            phase[alive], row[alive], walked[alive] = pm.track(phase[alive], core.pos[alive], before, walked[alive])
            d = phase[alive] - s0[alive]
            ahead = d % pm.n_stages if pm.cyclic else d
            done = (ahead >= 1) & (ahead <= cfg.stage_window) & ~terminal[alive]
            tau[alive[done]] = t + 1
            hit[alive[done]] = rd.nearest[row[alive[done]]]
            alive = alive[~done]
            if len(alive) == 0:
                break
        return steps

    def refine(self) -> int:
        """Add sample points where the current drawing goes; returns how many were added.

        Draws ``episode_steps`` steps from the demonstrations' mean start with the current
        policy; every position with no sample point within ``refine_spacing`` units becomes one
        (the first position in each ``refine_spacing`` square). A new point gets its stage from
        the knowledge, the current policy's and Q's readings there as its action and value (the
        drawing barely moves when it is added), an empty library, and is active at once. Only
        the policy is read here — not the reward map, not the standard trajectory.
        """
        cfg = self.cfg
        if self.pmap is not None:
            return self._refine_phase()
        new = off_the_states(self._drawing()[0], self.points, cfg.refine_spacing)
        n = len(new)
        if n == 0:
            return 0
        q_new = self.reader.read(self.Q[:, None], new)[:, 0]
        stage = self.know.stage_of(new)
        self._add_states(new, stage, self.policy(new), q_new)
        return n

    def _refine_phase(self) -> int:
        """:meth:`refine` over the memory state: the drawing starts with phase 0; a position
        becomes a state (with the phase the tracker had there) unless a state of that pass —
        its reading row's nearest — lies within ``refine_spacing``."""
        rd = self.reader
        path, ph = self._drawing()  # ph: the phase at each position but the last
        path = path[:-1]
        sel, row = off_the_phase_states(path, ph, rd, self.points, self.cfg.refine_spacing)
        if len(sel) == 0:
            return 0
        new, stage = path[sel], ph[sel]
        a_new = self.policy.field[row[sel]]
        q_new = PolicyReader._combine(rd.w[row[sel]], self.Q[rd.idx[row[sel]]][..., None], 0.0)[:, 0]
        self._add_states(new, stage, a_new, q_new)
        return len(sel)

    def _drawing(self) -> tuple[np.ndarray, np.ndarray | None]:
        """The current policy's drawing from the demonstrations' mean start: ``path (T + 1, 2)``
        and, with the phase state (drawn from phase 0), the tracker's phase at its first ``T``
        positions (else None). Drawn once per iteration, before refinement adds states, and
        shared by :meth:`refine` and the history (:meth:`_draw_history`); its ``T`` steps are
        counted in the iteration's ``pen_steps``."""
        if self._drawn is None or self._drawn[0] != self.iteration:
            pol = self.policy if self.pmap is None else self.policy.tracked(0)
            path = rollout(self.task, self.know.start[None], pol, coverage=False)["paths"][0]
            phases = None if self.pmap is None else np.array(pol.history, dtype=np.int64)[:, 0]
            self._drawn = (self.iteration, path, phases)
            self._drawn_steps = len(path) - 1
        return self._drawn[1], self._drawn[2]

    def _draw_history(self) -> None:
        """Sets what this iteration's drawing (:meth:`_drawing`) painted before each stage
        (:func:`kgrl.learn.history.painted_before`), the canvas its explorations start on."""
        path, phases = self._drawing()
        self._painted = painted_before(self.task, self.pmap, path, phases, self.cfg.phase.history.lag)

    def _add_states(self, new, stage, a_new, q_new) -> None:
        cfg, n = self.cfg, len(new)
        self.a = np.concatenate([self.a, a_new])
        self.a_know = np.concatenate([self.a_know, self.know.knowledge_action(new, self.rng, stage)])
        self.Q = np.concatenate([self.Q, q_new])
        self.lib_a = np.concatenate([self.lib_a, np.zeros((n, cfg.library_size, 2))])
        self.lib_v = np.concatenate([self.lib_v, np.full((n, cfg.library_size), -np.inf)])
        self.active_from = np.concatenate([self.active_from, np.full(n, self.iteration)])
        self._set_points(np.concatenate([self.points, new]), np.concatenate([self.stage, stage]))

    def _set_points(self, points: np.ndarray, stage: np.ndarray) -> None:
        self.points, self.stage = points, stage
        i = np.arange(len(points))
        # the knowledge's points and refinement's new states read far cells
        self.primary = (i < len(self.know.points)) | (i >= self.n_first)
        self.reader = make_reader(points, stage, self.primary, self.pmap, self.task.config, self.cfg)
        self._field = None

    def step(self) -> dict:
        """Run one complete iteration; returns its statistics."""
        cfg = self.cfg
        self._drawn_steps = 0
        added = self.refine() if self.iteration in cfg.refine_at else 0
        if self.pmap is not None and cfg.phase.history is not None:
            self._draw_history()
        drawn = self._drawn_steps
        ia = np.flatnonzero(self.active_from <= self.iteration)
        first, parent = self.candidates(ia)
        ro = self.rollouts(ia, first)
        G = ro["G"]
        rows = np.arange(len(ia))
        best = np.argmax(G, axis=1)
        a_dom, g_dom = first[rows, best], G[rows, best]
        # eq. 11 and the Q update
        a = self.a.copy()  # a new array: the cached policy field belongs to the old one
        a[ia] = self._renorm((1 - cfg.alpha_a) * self.a[ia] + cfg.alpha_a * a_dom)
        stuck = ia[ro["punished"].all(axis=1)] if self.pmap is not None and cfg.phase.rescue else ia[:0]
        a[stuck] = self._renorm(self.a_know[stuck])
        self.a = a
        g_q = G[:, 0] if cfg.q_target == "current" else g_dom
        self.Q[ia] = (1 - cfg.alpha_q) * self.Q[ia] + cfg.alpha_q * g_q
        self._update_library(ia, first, G, parent)
        self.iteration += 1
        self.last_stats = {
            "active": int(len(ia)),
            "pen_steps": int(ro["pen_steps"]) + drawn,
            "rollouts": int(G.size),
            "success_rate": float(ro["success"].mean()),
            "mean_Q": float(self.Q[ia].mean()),
            "mean_G_dom": float(g_dom.mean()),
            "refined": added,
            "n_points": int(len(self.points)),
            "rescued": int(len(stuck)),
        }
        return self.last_stats

    def _update_library(self, ia, first, G, parent) -> None:
        """Eq. 12 (see module doc), vectorised over the active points."""
        cfg = self.cfg
        n_loc = cfg.n_local
        lib_a, lib_v = self.lib_a[ia], self.lib_v[ia]
        loc_a, loc_g = first[:, -n_loc:] if n_loc else first[:, :0], G[:, -n_loc:] if n_loc else G[:, :0]
        r, c = np.nonzero(parent >= 0)
        p = parent[r, c]
        better = loc_g[r, c] > lib_v[r, p]
        lib_v[r, p] = (1 - cfg.alpha_l) * lib_v[r, p] + cfg.alpha_l * loc_g[r, c]
        rb, pb, cb = r[better], p[better], c[better]
        lib_a[rb, pb] = (1 - cfg.alpha_l) * lib_a[rb, pb] + cfg.alpha_l * loc_a[rb, cb]
        # merge: library ∪ {current, cone, locals of the current action}, unpunished only
        new_a = np.concatenate([first[:, : 1 + cfg.n_cone], loc_a], axis=1)
        new_g = np.concatenate([G[:, : 1 + cfg.n_cone], np.where(parent < 0, loc_g, -np.inf)], axis=1)
        new_g = np.where(new_g > -cfg.r_punish, new_g, -np.inf)
        all_a = np.concatenate([lib_a, new_a], axis=1)
        all_v = np.concatenate([lib_v, new_g], axis=1)
        keep = np.argsort(-all_v, axis=1, kind="stable")[:, : cfg.library_size]
        self.lib_a[ia] = np.take_along_axis(all_a, keep[..., None], 1)
        self.lib_v[ia] = np.take_along_axis(all_v, keep, 1)

    # -- state for resuming ----------------------------------------------------------------
    def state(self) -> dict:
        """Arrays and the RNG state needed to resume exactly where this run is."""
        return {
            "arrays": {
                "a": self.a,
                "Q": self.Q,
                "lib_a": self.lib_a,
                "lib_v": self.lib_v,
                "a_know": self.a_know,
                "points": self.points,
                "stage": self.stage,
                "active_from": self.active_from,
            },
            "iteration": self.iteration,
            "rng": self.rng.bit_generator.state,
            "config": asdict(self.cfg),
        }

    def load_state(self, arrays: dict, iteration: int, rng_state: dict) -> None:
        base = self.know.points  # the knowledge's points come first, refinement's after them
        points = arrays.get("points", base)
        n, k = len(points), len(base)
        want = {
            "a": (n, 2),
            "Q": (n,),
            "lib_a": (n, *self.lib_a.shape[1:]),
            "lib_v": (n, self.lib_v.shape[1]),
            "a_know": (n, 2),
        }
        if n > k:
            want.update(stage=(n,), active_from=(n,))
        bad = [
            f"{key}: {arrays[key].shape if key in arrays else 'missing'} vs {shape}"
            for key, shape in want.items()
            if key not in arrays or arrays[key].shape != shape
        ]
        if bad or n < k or not np.array_equal(points[:k], base):
            raise ConfigError(
                f"saved RL state does not match this knowledge/config ({'; '.join(bad) or 'sample points differ'})"
            )
        if n > k:
            self._set_points(points.copy(), arrays["stage"].copy())
            self.active_from = arrays["active_from"].copy()
        self.a, self.Q = arrays["a"].copy(), arrays["Q"].copy()
        self.lib_a, self.lib_v = arrays["lib_a"].copy(), arrays["lib_v"].copy()
        self.a_know = arrays["a_know"].copy()
        self.iteration = int(iteration)
        self.rng.bit_generator.state = rng_state


__all__ = ["RLConfig", "SampledRL", "STATES"]
