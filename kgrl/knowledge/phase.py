r"""Where in the stroke the pen is: the memory state's phase and its tracker.

The paper's policy reads the pen position alone. Where a stroke passes one place twice in
different directions — a loop that crosses itself, the up- and down-stroke of a narrow
loop, the legs of a cusp — one action per position cannot draw both passes. The *phase*
state adds the knowledge's time stage :math:`k \in \{0..S-1\}` (:mod:`kgrl.knowledge.stages`)
to the position, tracked along the drawing by a rule that uses only the knowledge (the
ProMP mean and its stages) and the pen's own path — never the reward map or the standard
trajectory.

**The map.** The canvas is covered by a grid of side ``res`` (the policy reader's). A cell
whose centre lies within ``radius`` units of the ProMP mean holds one *entry* per stage whose
part of the mean passes that close, with that distance :math:`d_{c,j}`. Cells without entries
are *far*; their stage is the knowledge's stage of the cell centre
(:meth:`kgrl.knowledge.extract.Knowledge.stage_of`), as for the position state.

**The tracker** (:meth:`PhaseMap.track`). After every move :math:`m = p - p_{prev}` the pen at
position :math:`p` (cell :math:`c`) with phase :math:`k` takes the phase

.. math::
    k' = \arg\min_{j \in E(c),\; -b \le \Delta(k, j) \le a}
         d_{c,j} + w \, \tfrac{1}{2} (1 - \hat m \cdot u_{c,j}),

:math:`\Delta(k, j)` the stages from :math:`k` to :math:`j` (cyclic for a closed stroke), ``a``
= ``ahead``, ``b`` = ``back``, :math:`u_{c,j}` the unit tangent of the mean where entry
:math:`(c, j)` is nearest, :math:`w` = ``heading`` (units): of the stages near the pen, the
nearest one within the window ahead of (or just behind) what it has drawn, a pass running
against the pen's own last move counting :math:`w` units farther. The heading term is what
keeps the phase on the pass being drawn where demonstrations copied beside the stroke put
the mean's *other* pass nearer to the pen (the two legs of a narrow loop, ~15 units apart);
without a move (the first step) it is 0. It therefore never jumps past a stage it has not
reached to a later pass that happens to lie close. If no entry lies within the window — the
pen was displaced away from where it was — it takes the nearest entry; in a far cell it
takes the cell's stage. Both recover a displaced pen from its position at once.

**Round the start of a closed stroke** the window is cyclic ahead but not behind: a step
back never goes from a stage :math:`k` to a stage :math:`j > k` (:math:`\Delta(k, j) < 0`
across the end). The last stage of a closed stroke lies where the first begins, so a pen
just set down at the start would otherwise take the last stage, the "stroke done" state,
and be sent to close a stroke it has not drawn (docs/experiments.md, "Tips with the longer horizon",
traced). Ahead, the last stage still moves on round to the first — where the drawing
closes.

**The travel rule** (``travel`` :math:`\rho`, 0 = off). The window above is in stages, and a
pen near the bottom of a narrow loop whose mean's legs lie close (copies drawn smaller than
the stroke) finds the up-leg's stage :math:`k + 2` within it while it is still going down:
the tracker would skip the loop's bottom. With the rule, a stage :math:`j = k + d`,
:math:`d \ge 1`, is in the window only once the pen has drawn
:math:`w \ge \rho \sum_{i=0}^{d-1} \ell_{k+i}` units since its phase last became :math:`k`
(:math:`\ell_s` the length of stage :math:`s`'s part of the mean; a pen starting at a
position counts as drawn how far into its stage that position lies,
:meth:`PhaseMap.walked_at`). Stepping back and the fallback to the nearest entry are not
limited, so a displaced pen still recovers at once.

The tracker's choice is also the policy's reading: entry :math:`(c, j)` reads the sampled
policy at the states of stages within ``band`` of :math:`j` (:class:`kgrl.learn.reader.PhaseReader`).

**When the phase is needed** (:func:`closest_return`, the ``'auto'`` state). A stroke needs
memory where it comes back to a place it has been: the ProMP mean's closest approach to itself
between points more than ``arc`` units apart along it (the shorter way round a closed
stroke). A loop that crosses itself has 0; a tip or cusp of interior angle :math:`\theta` has
about :math:`arc \cdot \sin(\theta / 2)`, a
smooth stroke about ``arc``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import NamedTuple

import numpy as np
from scipy.spatial import cKDTree

from kgrl.errors import ConfigError

PENALTY = 1e9
"""Added to the distance of an entry outside the tracker's window (a first-minimum search
over ``d + PENALTY·outside`` is the two-pass rule of the module doc)."""


class TrackerTables(NamedTuple):
    """The tracker's tables as the compiled kernels read them, by name
    (:func:`kgrl.learn.kernels._track`): :class:`PhaseMap`'s fields of the same names."""

    res: float
    lnx: int
    lny: int
    ent: np.ndarray
    ent_stage: np.ndarray
    ent_dist: np.ndarray
    far_stage: np.ndarray
    n_stages: int
    cyclic: bool
    ahead: int
    back: int
    ent_dir: np.ndarray
    heading: float
    stage_len: np.ndarray
    travel: float


@dataclass(frozen=True)
class PhaseMap:
    """The phase tracker's tables over the policy reader's grid.

    Attributes:
        res, nx, ny: the grid (cells of side ``res`` units, ``nx`` × ``ny``).
        ent: ``(n_cells, M)`` int64 entry ids of each cell, -1 padding (sorted by stage).
        ent_stage, ent_dist: ``(E,)`` each entry's stage and distance (units).
        ent_cell: ``(E,)`` each entry's cell.
        ent_dir: ``(E, 2)`` the unit tangent of the mean at each entry's nearest point.
        far_stage: ``(n_cells,)`` int64 the stage of a far cell's centre.
        n_stages, cyclic: the knowledge's stages.
        ahead, back: the tracker's window (stages).
        radius: entries exist for stages within this many units of a cell centre.
        heading: the tracker's weight of a pass against the pen's move, units (0 = none).
        stage_len: ``(S,)`` the length of each stage's part of the ProMP mean, units.
        travel: the share of a stage's length the pen draws before the tracker moves past
            it (0 = no such rule).
        ent_arc: ``(E,)`` units along the mean of each entry's nearest point.
    """

    res: float
    nx: int
    ny: int
    ent: np.ndarray
    ent_stage: np.ndarray
    ent_dist: np.ndarray
    ent_cell: np.ndarray
    far_stage: np.ndarray
    n_stages: int
    cyclic: bool
    ahead: int
    back: int
    radius: float
    ent_dir: np.ndarray
    heading: float = 0.0
    stage_len: np.ndarray | None = None
    travel: float = 0.0
    ent_arc: np.ndarray | None = None

    @property
    def n_cells(self) -> int:
        return self.nx * self.ny

    def centres(self) -> np.ndarray:
        """``(n_cells, 2)`` cell centres, row-major in y (as :meth:`cell_of` numbers them)."""
        xs = (np.arange(self.nx) + 0.5) * self.res
        ys = (np.arange(self.ny) + 0.5) * self.res
        gx, gy = np.meshgrid(xs, ys)
        return np.stack([gx.ravel(), gy.ravel()], 1)

    def cell_of(self, pos: np.ndarray) -> np.ndarray:
        """Grid cell of positions ``(n, 2)`` → ``(n,)`` (:meth:`PolicyReader.cell_of`)."""
        pos = np.asarray(pos, dtype=np.float64).reshape(-1, 2)
        ix = np.minimum((pos[:, 0] / self.res).astype(np.int64), self.nx - 1)
        iy = np.minimum((pos[:, 1] / self.res).astype(np.int64), self.ny - 1)
        return iy * self.nx + ix

    def delta(self, k: np.ndarray, j: np.ndarray) -> np.ndarray:
        """Stages from ``k`` to ``j``: cyclic in ``[-S/2, S/2)`` for a closed stroke."""
        d = np.asarray(j) - np.asarray(k)
        if self.cyclic:
            S = self.n_stages
            d = (d + S // 2) % S - S // 2
        return d

    def track(
        self, phase: np.ndarray, pos: np.ndarray, prev: np.ndarray | None = None, walked: np.ndarray | None = None
    ):
        """One tracker update (module doc) for pens at ``pos (n, 2)`` with ``phase (n,)``,
        that were at ``prev (n, 2)`` before their last move (None: no move known, no heading)
        and had drawn ``walked (n,)`` units since their phase last changed.

        Returns:
            ``(phase', row)``: the new phases ``(n,)`` and the reading row of each pen —
            its cell for a far cell, ``n_cells + entry`` otherwise (the layout of
            :class:`kgrl.learn.reader.PhaseReader`'s tables); with ``walked`` given, also
            ``walked' (n,)``. Without it the travel rule is not applied (nothing is known of
            the pen's path): for readings, not drawings.
        """
        phase = np.asarray(phase, dtype=np.int64).reshape(-1)
        c = self.cell_of(pos)
        e = self.ent[c]  # (n, M)
        valid = e >= 0
        es = np.where(valid, self.ent_stage[np.maximum(e, 0)], 0)
        d = self.delta(phase[:, None], es)
        inwin = (d >= -self.back) & (d <= self.ahead) & ~((d < 0) & (es > phase[:, None]))  # no step back round
        if walked is not None and self.travel > 0:
            w = np.asarray(walked, dtype=np.float64).reshape(-1)
            inwin &= w[:, None] >= self.travel * self._span(phase, d)
        cost = self.ent_dist[np.maximum(e, 0)] + PENALTY * ~inwin
        if prev is not None and self.heading > 0:
            cost = cost + self.heading * self._against(e, pos, prev)
        cost = np.where(valid, cost, np.inf)
        best = np.argmin(cost, axis=1)
        has = valid.any(axis=1)
        eb = e[np.arange(len(c)), best]
        new = np.where(has, self.ent_stage[np.maximum(eb, 0)], self.far_stage[c]).astype(np.int64)
        row = np.where(has, self.n_cells + eb, c).astype(np.int64)
        if walked is None:
            return new, row
        step = (
            0.0
            if prev is None
            else np.linalg.norm(
                np.asarray(pos, dtype=np.float64).reshape(-1, 2) - np.asarray(prev, dtype=np.float64).reshape(-1, 2),
                axis=1,
            )
        )
        return new, row, np.where(new == phase, np.asarray(walked, dtype=np.float64).reshape(-1) + step, 0.0)

    @property
    def stage_start(self) -> np.ndarray:
        """``(S + 1,)`` units along the mean where each stage starts (the last: the mean's
        length)."""
        return np.concatenate([[0.0], np.cumsum(self.stage_len)])

    def _span(self, phase: np.ndarray, d: np.ndarray) -> np.ndarray:
        """Units of the mean from the start of stage ``phase (n,)`` to the start of the
        stage ``d (n, M)`` ahead: the stages in between and ``phase``'s own (0 for d <= 0)."""
        S = self.n_stages
        cum = self.stage_start
        k = phase[:, None]
        j = k + np.maximum(d, 0)
        if self.cyclic:  # whole turns cannot happen: d <= ahead < S
            return np.where(j <= S, cum[np.minimum(j, S)] - cum[k], cum[S] - cum[k] + cum[np.clip(j - S, 0, S)])
        return cum[np.minimum(j, S)] - cum[k]

    def walked_at(self, phase: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """``(n,)`` units: how far into stage ``phase`` pens at ``pos`` are along the mean (the
        travel a tracker starting there counts as drawn; 0 where the cell has no entry of
        that stage)."""
        phase = np.asarray(phase, dtype=np.int64).reshape(-1)
        row = self.row_of(phase, pos)
        e = row - self.n_cells
        start = self.stage_start[phase]
        return np.where(e >= 0, np.maximum(self.ent_arc[np.maximum(e, 0)] - start, 0.0), 0.0)

    def arc_at(self, phase: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """``(n,)`` units along the ProMP mean of pens at ``pos`` with ``phase``: the start of
        their stage plus how far into it they are (:meth:`walked_at`)."""
        phase = np.asarray(phase, dtype=np.int64).reshape(-1)
        return self.stage_start[phase] + self.walked_at(phase, pos)

    def row_of(self, phase: np.ndarray, pos: np.ndarray) -> np.ndarray:
        """The reading row of pens at ``pos (n, 2)`` that have ``phase (n,)``: their cell's
        entry of that stage, or the cell (a far cell, or no entry of that stage)."""
        phase = np.asarray(phase, dtype=np.int64).reshape(-1)
        c = self.cell_of(pos)
        e = self.ent[c]
        hit = (e >= 0) & (self.ent_stage[np.maximum(e, 0)] == phase[:, None])
        first = np.argmax(hit, axis=1)
        return np.where(hit.any(axis=1), self.n_cells + e[np.arange(len(c)), first], c).astype(np.int64)

    def _against(self, e: np.ndarray, pos: np.ndarray, prev: np.ndarray) -> np.ndarray:
        """``(1 - m̂·u) / 2`` of every pen's move against its cell's entries ``e (n, M)``:
        0 along a pass, 1 against it; 0 for a pen that did not move."""
        m = np.asarray(pos, dtype=np.float64).reshape(-1, 2) - np.asarray(prev, dtype=np.float64).reshape(-1, 2)
        n = np.linalg.norm(m, axis=1, keepdims=True)
        mhat = np.where(n > 1e-9, m / np.maximum(n, 1e-9), 0.0)
        u = self.ent_dir[np.maximum(e, 0)]  # (n, M, 2)
        cos = np.einsum("nmk,nk->nm", u, mhat)
        return np.where(n > 1e-9, 0.5 * (1.0 - cos), 0.0)

    def initial(self, pos: np.ndarray) -> np.ndarray:
        """A phase for pens put down at ``pos`` with nothing drawn yet: the nearest stage
        (the tracker with no window), or the far cell's stage."""
        c = self.cell_of(pos)
        e = self.ent[c]
        valid = e >= 0
        cost = np.where(valid, self.ent_dist[np.maximum(e, 0)], np.inf)
        eb = e[np.arange(len(c)), np.argmin(cost, axis=1)]
        return np.where(valid.any(axis=1), self.ent_stage[np.maximum(eb, 0)], self.far_stage[c]).astype(np.int64)

    def tables(self) -> TrackerTables:
        """The tables for the compiled kernels (:class:`TrackerTables`)."""
        return TrackerTables(
            res=float(self.res),
            lnx=int(self.nx),
            lny=int(self.ny),
            ent=self.ent,
            ent_stage=self.ent_stage,
            ent_dist=self.ent_dist,
            far_stage=self.far_stage,
            n_stages=int(self.n_stages),
            cyclic=bool(self.cyclic),
            ahead=int(self.ahead),
            back=int(self.back),
            ent_dir=self.ent_dir,
            heading=float(self.heading),
            stage_len=self.stage_len,
            travel=float(self.travel),
        )


def dense_mean(mean_traj: np.ndarray, step_stage: np.ndarray, spacing: float = 1.0):
    """The ProMP mean resampled to at most ``spacing`` units between points, each point
    labelled with the stage of the time step it follows: ``(points (m, 2), stage (m,))``."""
    m = np.asarray(mean_traj, dtype=np.float64)
    seg = np.linalg.norm(np.diff(m, axis=0), axis=1)
    n_sub = np.maximum(np.ceil(seg / spacing).astype(np.int64), 1)
    t0 = np.repeat(np.arange(len(seg)), n_sub)
    frac = np.concatenate([np.arange(k) / k for k in n_sub]) if len(seg) else np.zeros(0)
    pts = m[t0] + frac[:, None] * (m[t0 + 1] - m[t0])
    pts = np.vstack([pts, m[-1:]])
    stage = np.concatenate([step_stage[t0], step_stage[-1:]])
    return pts, stage.astype(np.int64)


class TrackerRule(NamedTuple):
    """How the tracker follows the pen (module doc); :class:`kgrl.learn.rl_config.PhaseConfig`
    holds the run's."""

    radius: float = 15.0
    """A cell holds an entry for every stage whose part of the ProMP mean passes within this
    many units of its centre. It must reach past the reward band and the spread of the
    demonstrations, so that a pen drawing the stroke stays among entries."""
    ahead: int = 2
    """The window ahead, stages."""
    back: int = 1
    """The window behind, stages."""
    heading: float = 0.0
    """The weight of a pass against the pen's move, units."""
    travel: float = 0.0
    """The share of a stage's length the pen draws before the tracker moves past it (0 = none)."""

    def check(self) -> None:
        """Refuse a rule out of range, naming the option."""
        if not self.travel >= 0:
            raise ConfigError(f"phase travel must be >= 0, got {self.travel}", field="phase_travel")
        if self.radius <= 0:
            raise ConfigError(f"phase radius must be > 0, got {self.radius}", field="phase_radius")
        if self.ahead < 1 or self.back < 0:
            raise ConfigError(
                f"phase window needs ahead >= 1 and back >= 0, got {self.ahead}, {self.back}", field="phase_ahead"
            )
        if not self.heading >= 0:
            raise ConfigError(f"phase heading must be >= 0, got {self.heading}", field="phase_heading")


def build_phase_map(know, width: float, height: float, rule: TrackerRule = TrackerRule(), res: float = 2.0) -> PhaseMap:
    """The tracker's tables for a :class:`kgrl.knowledge.extract.Knowledge` on a
    ``width`` × ``height`` canvas (see the module doc), for the tracker ``rule``, on a grid of
    side ``res`` units (the policy reader's)."""
    rule.check()
    st = know.stages
    nx, ny = int(np.ceil(width / res)), int(np.ceil(height / res))
    pts, pst = dense_mean(st.mean_traj, st.step_stage, min(1.0, rule.radius / 4))
    xs, ys = (np.arange(nx) + 0.5) * res, (np.arange(ny) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    centres = np.stack([gx.ravel(), gy.ravel()], 1)
    cell, stage, dist, point = _nearest_entries(centres, pts, pst, rule.radius)
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(pts, axis=0), axis=1))])
    return PhaseMap(
        float(res),
        nx,
        ny,
        _entry_table(cell, nx * ny),
        stage.astype(np.int64),
        dist.astype(np.float64),
        cell,
        np.asarray(know.stage_of(centres), dtype=np.int64),
        int(st.n),
        bool(st.cyclic),
        int(rule.ahead),
        int(rule.back),
        float(rule.radius),
        np.ascontiguousarray(_unit_tangents(pts)[point]),
        float(rule.heading),
        _stage_lengths(st),
        float(rule.travel),
        along[point],
    )


def _unit_tangents(pts: np.ndarray) -> np.ndarray:
    """``(m, 2)`` the unit tangent at each point of the dense mean ``pts`` (zeros for a
    single point)."""
    tangent = np.gradient(pts, axis=0) if len(pts) > 1 else np.zeros_like(pts)
    tangent /= np.maximum(np.linalg.norm(tangent, axis=1, keepdims=True), 1e-12)
    return tangent


def _nearest_entries(centres: np.ndarray, pts: np.ndarray, pst: np.ndarray, radius: float):
    """The map's entries: per cell (``centres (n_cells, 2)``) and stage, the nearest point of
    the dense mean (``pts``, stages ``pst``) within ``radius`` units; returns ``(cell, stage,
    dist, point)`` per entry, sorted by cell, then stage."""
    pairs = cKDTree(centres).sparse_distance_matrix(cKDTree(pts), radius, output_type="ndarray")
    cell, point, dist = pairs["i"].astype(np.int64), pairs["j"].astype(np.int64), pairs["v"]
    stage = pst[point]
    # one entry per (cell, stage): the nearest of that stage's points
    order = np.lexsort((dist, stage, cell))
    cell, stage, dist, point = cell[order], stage[order], dist[order], point[order]
    first = np.ones(len(cell), dtype=bool)
    first[1:] = (cell[1:] != cell[:-1]) | (stage[1:] != stage[:-1])
    return cell[first], stage[first], dist[first], point[first]


def _entry_table(cell: np.ndarray, n_cells: int) -> np.ndarray:
    """``(n_cells, M)`` int64: each cell's entry ids (entries sorted by cell, ``cell`` their
    cells) in their order, -1 padding; ``M`` the most entries of a cell (at least 1)."""
    count = np.bincount(cell, minlength=n_cells)
    M = max(int(count.max()) if len(count) else 0, 1)
    slot = np.arange(len(cell)) - np.repeat(np.cumsum(count) - count, count)
    ent = np.full((n_cells, M), -1, dtype=np.int64)
    ent[cell, slot] = np.arange(len(cell))
    return ent


def _stage_lengths(st) -> np.ndarray:
    """``(S,)`` float64: the length of each stage's part of the ProMP mean, units."""
    seg = np.linalg.norm(np.diff(np.asarray(st.mean_traj, dtype=np.float64), axis=0), axis=1)
    stage_len = np.bincount(np.asarray(st.step_stage[:-1], dtype=np.int64), seg, minlength=int(st.n))
    return np.ascontiguousarray(stage_len[: int(st.n)], dtype=np.float64)


def phase_states(
    pmap: PhaseMap, points: np.ndarray, point_stage: np.ndarray, band: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    r"""The memory state's sample states from the position state's sample points.

    Every point :math:`p` keeps its own state :math:`(p, s(p))`. A point that another pass of
    the stroke comes close to — an entry of its cell whose stage :math:`j` is more than
    ``band`` stages from :math:`s(p)` — gets a second state :math:`(p, j)` per such pass: of the
    entries within ``band`` stages of each other, the nearest one. Far from the stroke and
    along a stroke that never comes back to itself, the states are the points.

    Returns:
        ``(positions (m, 2), stages (m,), origin (m,))``, the points' own states first (in
        their order), ``origin`` the point each state was made from.
    """
    points = np.asarray(points, dtype=np.float64).reshape(-1, 2)
    s = np.asarray(point_stage, dtype=np.int64).reshape(-1)
    e = pmap.ent[pmap.cell_of(points)]  # (n, M)
    valid = e >= 0
    es = np.where(valid, pmap.ent_stage[np.maximum(e, 0)], -1)
    ed = np.where(valid, pmap.ent_dist[np.maximum(e, 0)], np.inf)
    other = valid & (np.abs(pmap.delta(s[:, None], es)) > band)
    # an entry is a pass's representative if no other entry within band stages is nearer
    close = np.abs(pmap.delta(es[:, :, None], es[:, None, :])) <= band  # (n, M, M)
    nearer = (ed[:, None, :] < ed[:, :, None]) | (
        (ed[:, None, :] == ed[:, :, None])
        & (np.arange(e.shape[1])[None, None, :] < np.arange(e.shape[1])[None, :, None])
    )
    beaten = (close & nearer & other[:, None, :]).any(axis=2)
    keep = other & ~beaten
    r, c = np.nonzero(keep)
    pos = np.concatenate([points, points[r]])
    stage = np.concatenate([s, es[r, c]])
    origin = np.concatenate([np.arange(len(points)), r])
    return pos, stage.astype(np.int64), origin.astype(np.int64)


def phase_feature(phase: np.ndarray, n_stages: int) -> np.ndarray:
    """The phase as the BC network sees it: :math:`\\varphi = (k + 1/2) / S \\in (0, 1)`."""
    return (np.asarray(phase, dtype=np.float64) + 0.5) / max(int(n_stages), 1)


def closest_return(mean_traj: np.ndarray, cyclic: bool, arc: float = 30.0) -> float:
    """Units: the closest two points of the ProMP mean ``(T, 2)`` (resampled to 1 unit) come
    to each other among those more than ``arc`` units apart along it — cyclic (the shorter
    way round) for a closed stroke; inf if no such pair lies within ``arc``."""
    p, _ = dense_mean(mean_traj, np.zeros(len(mean_traj), dtype=np.int64), 1.0)
    along = np.concatenate([[0.0], np.cumsum(np.linalg.norm(np.diff(p, axis=0), axis=1))])
    pairs = cKDTree(p).query_pairs(float(arc), output_type="ndarray")
    if len(pairs) == 0:
        return float("inf")
    sep = np.abs(along[pairs[:, 0]] - along[pairs[:, 1]])
    if cyclic:
        sep = np.minimum(sep, along[-1] - sep)
    d = np.linalg.norm(p[pairs[:, 0]] - p[pairs[:, 1]], axis=1)[sep > arc]
    return float(d.min()) if len(d) else float("inf")


__all__ = [
    "PhaseMap",
    "TrackerTables",
    "TrackerRule",
    "build_phase_map",
    "closest_return",
    "phase_states",
    "dense_mean",
    "phase_feature",
    "PENALTY",
]
