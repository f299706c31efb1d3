r"""Human skill knowledge: from demonstrations to a knowledge policy over the task space.

demos → DTW alignment (:mod:`kgrl.knowledge.dtw`) → ProMP (:mod:`kgrl.knowledge.promp`) → time stages
(:mod:`kgrl.knowledge.stages`) → knowledge policy (eq. 6, :meth:`Knowledge.knowledge_action`), and
the sampled states of §4.1 (:mod:`kgrl.knowledge.sampling`). A function of the demonstrations and the
canvas size only — never of the reward map.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, replace
from pathlib import Path

import numpy as np

from kgrl.config import at_most, require
from kgrl.errors import ConfigError, RunFolderError
from kgrl.io import atomic_write_json, atomic_write_npz, load_npz, read_json
from kgrl.knowledge.dtw import align_demos
from kgrl.knowledge.promp import ProMP
from kgrl.knowledge.sampling import SamplingConfig, sample_task_space
from kgrl.knowledge.stages import TimeStages, segment_stages
from kgrl.task import TaskConfig

TARGETS = ("stage", "ahead")
"""The rules for eq. 6's target (:attr:`KnowledgeConfig.target`)."""


@dataclass(frozen=True)
class KnowledgeConfig:
    """Parameters of knowledge extraction (paper §3.1, §4.1)."""

    n_points: int = 0
    """Length N of the aligned timeline (0 = the DTW reference's length)."""
    n_basis: int = 40
    """Gaussian basis functions per ProMP dimension (with ``basis_spacing``: at least this many)."""
    basis_spacing: float = 10.0
    """Units of the demonstrations' mean arc length per basis function: > 0 gives a stroke of
    length L (units) max(n_basis, ⌈L / basis_spacing⌉) functions (at most one per aligned
    point), so a long word is resolved as finely as a short stroke (40 functions over a
    2,000-unit word are one per 50 units, which rounds its loops and tips off; over the
    flower's ~600 one per 15); 0 = always ``n_basis`` (the paper gives no n; ``--preset
    paper`` keeps 40); 0 < spacing < 1 unit is refused. How 10 was chosen: docs/experiments.md, "A basis
    per length". ``knowledge.json`` records the count used as ``n_basis``."""
    ridge: float = 1e-6
    """Ridge term of the per-demonstration weight regression."""
    cov_reg: float = 1e-2
    """Added to the weight covariance Σ_w (it has rank <= n_demos - 1 otherwise)."""
    sigma_y: float = 1.0
    """ProMP observation noise σ_y (units) used when conditioning on a sample point."""
    l_thre: float = 20.0
    """Largest distance (units) from a stage's first point (eq. 4)."""
    t_thre: int = 20
    """Largest stage duration in steps (eq. 4; paper: 20); 0 = derived from how densely the
    demonstrations were recorded (:func:`derived_t_thre`). Measured on the shape suite and on
    flower demonstrations recorded 5x denser (1500-2400 points: 108 stages at 20, 33 derived),
    the two gave the same coverage within seed noise, so the paper's value stays the default."""
    stage_cov_reg: float = 25.0
    """Added to each stage Gaussian's covariance (units²)."""
    turn_back: float = 0.0
    """A stage also ends where the mean has come back more than this many units towards the
    stage's first point (:func:`kgrl.knowledge.stages.segment_stages`): the way into a tip
    and the way out become two stages, which the phase state can tell apart. 0 (default) =
    off, the paper's eq. 4. A value of about a reward cell (2 units) exceeds the mean's wobble
    along a straight or gently curved stretch, so only turning points split. Why it is off:
    docs/experiments.md, "The stem traced further, and a stage rule for it"."""
    stage_rule: str = "density"
    """Stage of a point: 'density' (paper: highest stage log-density) or 'nearest' (stage of
    the nearest mean-trajectory point: stage Gaussians' long axes mislabel points far from
    the demos)."""
    target: str = "ahead"
    """Where eq. 6's target :math:`P^{target}` lies (:meth:`Knowledge.knowledge_action`):
    'stage' (the paper: the mean of the conditioned trajectory over the stage ``lookahead``
    ahead) or 'ahead' (the conditioned trajectory ``ahead_min``..``ahead_max`` units along the
    mean from the point's own time). Where a stroke turns sharply the next stage's window lies
    on the far leg, so the paper's target — and the exploration cone around it — points across
    the tip; 'ahead' follows the mean into it (docs/experiments.md, "Sharp tips")."""
    lookahead: int = 1
    """'stage' target: it lies this many stages ahead (paper: the next stage)."""
    target_spread: float = 0.5
    """'stage' target: the window starts at a random time within ± this fraction of half the
    next stage's duration around its midpoint, and ends at its t_end (eq. 6)."""
    ahead_min: float = 2.0
    """'ahead' target: nearest distance along the mean, units (half a pen step)."""
    ahead_max: float = 10.0
    """'ahead' target: farthest distance along the mean, units; the distance is drawn uniformly
    in [ahead_min, ahead_max] per point and call (the paper's random τ). Short enough that the
    target stays on the near leg of a sharp tip (how it was chosen: docs/experiments.md, "Sharp tips")."""
    closed: str = "auto"
    """Closed stroke ('auto': the ProMP mean ends within l_thre of its start; 'yes'; 'no')."""

    def __post_init__(self) -> None:
        if self.stage_rule not in ("density", "nearest"):
            raise ConfigError(f"stage_rule must be 'density' or 'nearest', got {self.stage_rule!r}")
        if self.closed not in ("auto", "yes", "no"):
            raise ConfigError(f"closed must be 'auto', 'yes' or 'no', got {self.closed!r}")
        if not 0 <= self.target_spread <= 1:
            raise ConfigError(f"target_spread must be in [0, 1], got {self.target_spread}")
        if self.target not in TARGETS:
            raise ConfigError(f"target must be one of {TARGETS}, got {self.target!r}", field="target")
        require(self, "positive", "ahead_min")
        unread = [
            f
            for f in (("lookahead", "target_spread") if self.target == "ahead" else ("ahead_min", "ahead_max"))
            if getattr(self, f) != KnowledgeConfig.__dataclass_fields__[f].default
        ]
        if unread:
            raise ConfigError(
                f"{unread[0]} is read by the {'stage' if self.target == 'ahead' else 'ahead'!r} "
                f"target only, and target is {self.target!r}",
                field=unread[0],
            )
        if self.ahead_max < self.ahead_min:
            raise ConfigError(
                f"ahead_max must be >= ahead_min ({self.ahead_min}), got {self.ahead_max}", field="ahead_max"
            )
        require(self, "at_least_one", "lookahead")
        require(self, "non_negative", "t_thre", "n_points", "ridge", "cov_reg", "stage_cov_reg", "turn_back")
        require(self, "positive", "sigma_y", "l_thre")
        require(self, "non_negative", "basis_spacing")
        if 0 < self.basis_spacing < 1:
            raise ConfigError(
                f"basis_spacing must be 0 (n_basis fixed) or >= 1 unit, got {self.basis_spacing}", field="basis_spacing"
            )
        if self.n_basis < 2:
            raise ConfigError(f"n_basis must be >= 2, got {self.n_basis}", field="n_basis")
        if 0 < self.n_points < 2:
            raise ConfigError(
                f"n_points must be 0 (the reference's length) or >= 2, got {self.n_points}", field="n_points"
            )
        at_most(self, 20_000, "n_points", why=" (a timeline point every ~0.1 unit of a long word)")
        at_most(self, 2_000, "n_basis", why=" basis functions")
        at_most(self, 10_000, "lookahead", why=" stages")


@dataclass
class Knowledge:
    """Everything extracted from the demonstrations.

    Attributes:
        aligned: ``(n_demos, N, 2)`` DTW-aligned demonstrations.
        promp: the fitted :class:`ProMP`.
        stages: the :class:`TimeStages`.
        points: ``(n_samples, 2)`` sampled task-space states (§4.1).
        point_stage: ``(n_samples,)`` their time stages.
        density: ``(ny_areas, nx_areas)`` demonstration points per area.
    """

    config: KnowledgeConfig
    sampling: SamplingConfig
    aligned: np.ndarray
    reference: int
    promp: ProMP
    stages: TimeStages
    points: np.ndarray
    point_stage: np.ndarray
    density: np.ndarray
    start: np.ndarray

    def stage_of(self, points: np.ndarray) -> np.ndarray:
        """Time stage of arbitrary points ``(n, 2)`` (rule from the config)."""
        return self.stages.stage_of(points, self.config.stage_rule)

    def knowledge_action(
        self, points: np.ndarray, rng: np.random.Generator | int | None = None, stage: np.ndarray | None = None
    ) -> np.ndarray:
        r"""Eq. 6, :math:`a_{know} = P^{target} - P^{sample}`, for many points at once.

        ``target`` 'stage' (the paper): for a point :math:`P` of stage :math:`s`, condition
        the ProMP at :math:`t_s` (eq. 5) on :math:`P`; the generated target trajectory is the
        conditioned mean; :math:`P^{target}` is its mean over :math:`[\tau, t_{end}(s')]`,
        :math:`s'` the stage ``lookahead`` ahead, :math:`\tau` drawn uniformly within
        ± ``target_spread`` · half its duration around its midpoint.

        ``target`` 'ahead': see :meth:`_ahead_action` (the point's own time, not its stage's).

        Args:
            points: ``(n, 2)``.
            rng: seed or generator for :math:`\tau`.
            stage: their stages (default :meth:`stage_of`).

        Returns:
            ``(n, 2)`` actions in units (not clipped to the step bound).
        """
        rng = np.random.default_rng(rng)
        p = np.asarray(points, dtype=np.float64)
        st = self.stages
        s = self.stage_of(p) if stage is None else np.asarray(stage)
        if self.config.target == "ahead":
            return self._ahead_action(p, s, rng)
        s_next = st.next_stage(s, self.config.lookahead)
        a, b = st.t_start[s_next], st.t_end[s_next]
        mid = (a + b) / 2.0
        half = self.config.target_spread * (b - a) / 2.0
        tau = np.clip(np.rint(mid + rng.uniform(-1, 1, len(p)) * half), a, b).astype(int)
        # conditioned mean = base(τ) + gain_s(τ) · innovation; window means via prefix sums
        base = self.promp.mean()  # (N, 2)
        cbase = np.vstack([np.zeros((1, 2)), np.cumsum(base, axis=0)])
        cgain, inv = self._stage_gains()
        inv = inv[s]
        cnt = (b - tau + 1)[:, None]
        win_base = (cbase[b + 1] - cbase[tau]) / cnt
        win_gain = (cgain[inv, b + 1] - cgain[inv, tau]) / cnt
        innov = p - self.promp.mean(st.times[s])
        target = win_base + win_gain * innov
        return target - p

    def _ahead_action(self, p: np.ndarray, s: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        r"""Eq. 6 with the target ``u`` units ahead of the point's own time along the mean.

        The point's time :math:`t_P` is that of the nearest mean point within its stage's
        window :math:`[t_{start}(s), t_{end}(s)]` (so at a crossing the stage says which pass).
        Condition the ProMP at :math:`t_P` on :math:`P` (eq. 5); :math:`P^{target}` is the
        conditioned mean at :math:`\tau`, the time at arc length :math:`\ell(t_P) + u` along
        the mean, :math:`u \sim U[` ``ahead_min``, ``ahead_max`` :math:`]`. Past an open stroke's
        end the target goes on along the mean's last direction; a closed one wraps. Near the
        mean the action follows it (into a tip, round a loop's bottom); far from it the
        conditioning's gain has decayed by :math:`\tau` and the action leads back to it."""
        st, cfg = self.stages, self.config
        base = st.mean_traj
        n_t = len(base)
        width = int((st.t_end - st.t_start).max()) + 1
        t = st.t_start[s][:, None] + np.arange(width)[None]
        inside = t <= st.t_end[s][:, None]
        t = np.minimum(t, n_t - 1)
        d = np.where(inside, ((p[:, None] - base[t]) ** 2).sum(-1), np.inf)
        tp = t[np.arange(len(p)), np.argmin(d, 1)]
        seg = np.linalg.norm(np.diff(base, axis=0), axis=1)
        arc = np.concatenate([[0.0], np.cumsum(seg)])
        want = arc[tp] + rng.uniform(cfg.ahead_min, cfg.ahead_max, len(p))
        beyond = np.zeros(len(p))
        if st.cyclic:
            loop = arc[-1] + np.linalg.norm(base[0] - base[-1])
            want = np.where(want > arc[-1], want - loop, want)
            want = np.maximum(want, 0.0)
        else:
            beyond = np.maximum(want - arc[-1], 0.0)
        tau = np.minimum(np.searchsorted(arc, want), n_t - 1)
        phi = self.promp.basis()  # (N, B)
        gain = self._time_gains()[tp]  # (n, 2, B)
        cond = base[tau] + np.einsum("nb,ndb->nd", phi[tau], gain) * (p - base[tp])
        end_dir = base[-1] - base[max(0, np.searchsorted(arc, arc[-1] - cfg.ahead_max) - 1)]
        end_dir = end_dir / max(np.linalg.norm(end_dir), 1e-12)
        return cond + beyond[:, None] * end_dir - p

    def _time_gains(self) -> np.ndarray:
        """The conditioning gain :math:`K_t` (eq. 5) of a position observation at every time
        of the timeline, ``(N, 2, n_basis)``; computed once per knowledge."""
        key = (id(self.promp), self.config.sigma_y)
        cached = getattr(self, "_tgains", None)
        if cached is None or cached[0] != key:
            gains = np.stack([self.promp.gain(t, self.config.sigma_y) for t in range(self.promp.n_steps)])
            cached = self._tgains = (key, gains)
        return cached[1]

    def _stage_gains(self) -> tuple[np.ndarray, np.ndarray]:
        r"""Prefix sums over time of :math:`\Phi K_t^\top` (the conditioning gain of eq. 5
        seen along the trajectory) for every stage's conditioning time :math:`t_s`, and each
        stage's row in them. They depend on the ProMP, the stages and ``sigma_y`` only, so
        they are computed once (RL asks for the knowledge action every iteration)."""
        key = (id(self.promp), id(self.stages), self.config.sigma_y)
        cached = getattr(self, "_gains", None)
        if cached is None or cached[0] != key:
            uniq, inv = np.unique(self.stages.times, return_inverse=True)
            phi = self.promp.basis()
            gains = np.stack([phi @ self.promp.gain(t, self.config.sigma_y).T for t in uniq])
            cgain = np.concatenate([np.zeros((len(uniq), 1, 2)), np.cumsum(gains, axis=1)], axis=1)
            cached = self._gains = (key, cgain, inv.reshape(-1))
        return cached[1], cached[2]

    # -- files -------------------------------------------------------------------------
    def save(self, out_dir: str | Path) -> None:
        """Write ``knowledge.npz`` and ``knowledge.json`` into ``out_dir`` (atomically)."""
        out = Path(out_dir)
        st = self.stages
        atomic_write_npz(
            out / "knowledge.npz",
            {
                "aligned": self.aligned,
                "mu_w": self.promp.mu_w,
                "cov_w": self.promp.cov_w,
                "t_start": st.t_start,
                "t_end": st.t_end,
                "stage_means": st.means,
                "stage_covs": st.covs,
                "mean_traj": st.mean_traj,
                "points": self.points,
                "point_stage": self.point_stage,
                "density": self.density,
                "start": self.start,
            },
        )
        atomic_write_json(
            out / "knowledge.json",
            {
                "config": asdict(self.config),
                "sampling": asdict(self.sampling),
                "reference_demo": self.reference,
                "n_steps": self.promp.n_steps,
                "sigma_y": self.promp.sigma_y,
                "cyclic": st.cyclic,
                "n_stages": st.n,
                "n_samples": int(len(self.points)),
            },
        )

    @classmethod
    def load(cls, folder: str | Path) -> Knowledge:
        """Read what :meth:`save` wrote."""
        from kgrl.config import dataclass_from_dict

        folder = Path(folder)
        npz, js = folder / "knowledge.npz", folder / "knowledge.json"
        for f in (npz, js):
            if not f.exists():
                raise RunFolderError(f"{folder}: missing {f.name} (write it with `kgrl knowledge`)")
        meta = read_json(js)
        d = load_npz(
            npz,
            keys=(
                "aligned",
                "mu_w",
                "cov_w",
                "t_start",
                "t_end",
                "stage_means",
                "stage_covs",
                "mean_traj",
                "points",
                "point_stage",
                "density",
                "start",
            ),
        )
        missing = [k for k in ("config", "sampling", "n_steps", "sigma_y", "cyclic", "reference_demo") if k not in meta]
        if missing:
            raise RunFolderError(f"{js}: missing field(s) {missing}")
        saved = meta["config"]
        if isinstance(saved, dict) and "target" not in saved:  # knowledge from before the target rule
            saved = {**saved, "target": "stage"}
        cfg = dataclass_from_dict(KnowledgeConfig, saved, str(js))
        samp = dataclass_from_dict(SamplingConfig, meta["sampling"], str(js))
        promp = ProMP(d["mu_w"], d["cov_w"], int(meta["n_steps"]), float(meta["sigma_y"]))
        st = TimeStages(
            d["t_start"],
            d["t_end"],
            d["stage_means"],
            d["stage_covs"],
            d["mean_traj"],
            bool(meta["cyclic"]),
            cfg.stage_rule,
        )
        return cls(
            cfg,
            samp,
            d["aligned"],
            int(meta["reference_demo"]),
            promp,
            st,
            d["points"],
            d["point_stage"],
            d["density"],
            d["start"],
        )


T_THRE_PAPER = 20
"""The paper's stage duration bound (steps), the floor of :func:`derived_t_thre`."""
T_THRE_REACH = 1.2
""":func:`derived_t_thre`: a stage may last as long as the demonstrator takes, at their mean
speed, for this many ``l_thre``."""


def derived_t_thre(mean_traj: np.ndarray, l_thre: float) -> int:
    r"""Eq. 4's duration bound from the demonstrations' sampling:
    :math:`t_{thre} = \max(20, \lceil 1.2\, l_{thre} / \bar s \rceil)`, :math:`\bar s` the ProMP
    mean's arc length per timeline step (units/step).

    The time bound is meant for where the demonstrator slows down; in steps, it depends on
    how densely the demonstrations were recorded. At the paper's flower (~450 points for
    ~640 units, :math:`\bar s` ≈ 1.4) the rule gives the paper's 20; a short stroke recorded
    with as many points (a 190-unit tick, :math:`\bar s` ≈ 0.44) gets 55, so its stages are
    cut by length like the flower's, not every 9 units by time.
    """
    seg = np.linalg.norm(np.diff(np.asarray(mean_traj, dtype=np.float64), axis=0), axis=1)
    s_bar = seg.sum() / max(len(seg), 1)
    if s_bar <= 0:
        return T_THRE_PAPER
    return max(T_THRE_PAPER, int(np.ceil(T_THRE_REACH * l_thre / s_bar)))


def basis_count(aligned: np.ndarray, n_basis: int, spacing: float) -> int:
    r""":math:`\max(n_{basis}, \min(\lceil L / s \rceil, N))`, :math:`L` the arc length (units)
    of the mean of the aligned demonstrations ``(n_demos, N, 2)``
    (:attr:`KnowledgeConfig.basis_spacing`): at most one function per aligned point, past which
    the extra weights would only be set by the ridge term."""
    aligned = np.asarray(aligned, dtype=np.float64)
    mean = aligned.mean(axis=0)
    length = float(np.linalg.norm(np.diff(mean, axis=0), axis=1).sum())
    return max(int(n_basis), min(int(np.ceil(length / spacing)), aligned.shape[1]))


def extract_knowledge(
    demos: list[np.ndarray],
    config: KnowledgeConfig = KnowledgeConfig(),
    sampling: SamplingConfig = SamplingConfig(),
    task_config: TaskConfig = TaskConfig(),
) -> Knowledge:
    """Run the whole extraction on ``demos`` (list of ``(n_i, 2)``)."""
    if len(demos) < 2:
        raise ConfigError(f"knowledge extraction needs at least 2 demonstrations, got {len(demos)}")
    aligned, ref = align_demos(demos, config.n_points or None)
    if config.basis_spacing > 0:  # knowledge.json then records the count used
        config = replace(config, n_basis=basis_count(aligned, config.n_basis, config.basis_spacing))
    promp = ProMP.fit(aligned, config.n_basis, config.ridge, config.cov_reg, config.sigma_y)
    mean = promp.mean()
    if config.t_thre == 0:  # knowledge.json then records the value used
        config = replace(config, t_thre=derived_t_thre(mean, config.l_thre))
    if config.closed == "auto":
        cyclic = bool(np.linalg.norm(mean[-1] - mean[0]) <= config.l_thre)
    else:
        cyclic = config.closed == "yes"
    stages = segment_stages(
        mean, aligned, config.l_thre, config.t_thre, config.stage_cov_reg, cyclic, config.stage_rule, config.turn_back
    )
    points, density = sample_task_space(task_config, demos, sampling)
    point_stage = stages.stage_of(points, config.stage_rule)
    start = np.mean([d[0] for d in demos], axis=0)
    return Knowledge(config, sampling, aligned, ref, promp, stages, points, point_stage, density, start)


__all__ = ["TARGETS", "KnowledgeConfig", "Knowledge", "extract_knowledge", "derived_t_thre", "basis_count"]
