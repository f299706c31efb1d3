"""The drawing scene: our MJCF (table, paper, lights, cameras) + menagerie's Panda + a pen.

Composed with ``MjSpec``: ``assets/scene.xml`` is loaded, the Panda (``panda_nohand.xml``)
gets gravity compensation on link1..link7 and a spring-loaded pen on link7's flange, and is
attached at the world origin. The choices (their numbers: docs/design.md):

* gravity compensation on the arm links: without it the position servos sag, the ink runs
  off the path and the pen's spring bottoms out;
* a *sprung* pen (a slide joint of ~300 N/m, ~0.5 N preload, ~8 mm travel): a rigid pen
  presses tens of newtons on the paper and inks only where the tracking error happens to
  push it down;
* menagerie's ``implicitfast`` integrator (explicit Euler is unstable with these servos); the
  paper's contact with ``priority=1``, solref (0.004, 1), solimp (0.95, 0.99, 0.0005): stiff
  enough for sub-0.1 mm penetration;
* the IK targets a rigid site on link7, not the sprung tip, with the pen's slide frozen;
* after a pen lift the contact lingers while the spring unloads (the motion waits for it).

The pen (all in link7's frame, +z out of the flange, metres):

* ``pen_mount`` at the flange (z = 0.107): a rigid holder;
* ``pen``: a body on a slide joint ``pen_slide`` along +z, range ``[-travel, 0]`` (0 = fully
  extended), stiffness ``stiffness`` with ``springref = preload / stiffness``, so the pen rests
  on its stop with ``preload`` newtons and small tracking errors neither lift it off the
  paper nor crush it;
* ``pen_tip``: a sphere at the pen's end, the only geom that touches the paper;
* ``pen_site``: a *rigid* site on link7 where the tip is at rest — the IK target.

Only the pen tip and the paper collide (contype/conaffinity 2); the arm has no contacts.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import mujoco
import numpy as np

from kgrl.config import require
from kgrl.errors import RobotError
from robot.scene.mapping import PaperLayout
from robot.scene.model import panda_xml

_HERE = Path(__file__).resolve().parent
ASSETS = next(
    (
        d
        for d in (
            _HERE.parent / "assets",  # an installed wheel: robot/assets
            _HERE.parent.parent / "assets",
        )  # the source tree: assets/
        if (d / "scene.xml").exists()
    ),
    _HERE.parent.parent / "assets",
)
"""Our MJCF (``scene.xml``): the top-level ``assets/`` of the source tree, shipped in a wheel
as ``robot/assets/``."""
FLANGE_Z = 0.107
PREFIX = "panda/"  # names of everything attached from the Panda spec (pen included)
ARM_JOINTS = tuple(f"{PREFIX}joint{i}" for i in range(1, 8))
HOME = np.array([0.0, 0.0, 0.0, -1.57079, 0.0, 1.57079, -0.7853])


@dataclass(frozen=True)
class PenConfig:
    """The spring-loaded pen."""

    length: float = 0.10
    """Flange to tip at rest, m."""
    stiffness: float = 300.0
    """Spring stiffness along the pen axis, N/m."""
    damping: float = 8.0
    """Slide damping, N·s/m."""
    preload: float = 0.5
    """Spring force at full extension, N."""
    travel: float = 0.008
    """Slide travel, m."""
    tip_radius: float = 0.0015
    """Radius of the tip sphere, m."""
    mass: float = 0.02
    """Mass of the sliding part, kg."""

    def __post_init__(self) -> None:
        require(self, "positive", "length", "stiffness", "travel", "tip_radius", "mass")
        require(self, "non_negative", "damping", "preload")


@dataclass
class Scene:
    """A compiled scene and the indices the controller needs."""

    model: mujoco.MjModel
    layout: PaperLayout
    pen: PenConfig
    arm_qpos: np.ndarray  # (7,) qpos addresses of joint1..7
    arm_dof: np.ndarray  # (7,) dof addresses
    arm_act: np.ndarray  # (7,) actuator ids
    pen_dof: int
    pen_qpos: int
    tip_geom: int
    paper_geom: int
    pen_site: int

    def home_qpos(self) -> np.ndarray:
        q = np.zeros(self.model.nq)
        q[self.arm_qpos] = HOME
        return q

    def servo_lag(self) -> np.ndarray:
        """kv/kp of each arm actuator, s (the position servo's lag, fed forward)."""
        kp = self.model.actuator_gainprm[self.arm_act, 0]
        kv = -self.model.actuator_biasprm[self.arm_act, 2]
        return kv / kp


def _add_pen(link7, pen: PenConfig) -> None:
    mount = link7.add_body(name="pen_mount", pos=[0, 0, FLANGE_Z])
    mount.add_geom(
        name="pen_holder",
        type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        size=[0.014, 0.02, 0],
        pos=[0, 0, 0.02],
        rgba=[0.2, 0.2, 0.22, 1],
        contype=0,
        conaffinity=0,
        mass=0.05,
    )
    body = mount.add_body(name="pen", pos=[0, 0, 0])
    body.add_joint(
        name="pen_slide",
        type=mujoco.mjtJoint.mjJNT_SLIDE,
        axis=[0, 0, 1],
        range=[-pen.travel, 0.0],
        limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        stiffness=pen.stiffness,
        damping=pen.damping,
        springref=pen.preload / pen.stiffness,
        armature=0.001,
        solref_limit=[0.004, 1.0],
    )
    half = (pen.length - 0.04) / 2
    body.add_geom(
        name="pen_body",
        type=mujoco.mjtGeom.mjGEOM_CAPSULE,
        size=[0.005, half, 0],
        pos=[0, 0, 0.04 + half - 0.005],
        rgba=[0.1, 0.25, 0.7, 1],
        contype=0,
        conaffinity=0,
        mass=pen.mass * 0.9,
    )
    body.add_geom(
        name="pen_tip",
        type=mujoco.mjtGeom.mjGEOM_SPHERE,
        size=[pen.tip_radius, 0, 0],
        pos=[0, 0, pen.length - pen.tip_radius],
        rgba=[0.05, 0.05, 0.05, 1],
        contype=2,
        conaffinity=2,
        condim=3,
        friction=[0.3, 0.005, 0.0001],
        mass=pen.mass * 0.1,
    )
    link7.add_site(name="pen_site", pos=[0, 0, FLANGE_Z + pen.length], size=[0.002, 0, 0], rgba=[1, 0, 0, 0], group=4)


def _load_spec(path: Path) -> mujoco.MjSpec:
    try:
        return mujoco.MjSpec.from_file(str(path))
    except Exception as exc:  # mujoco raises ValueError with the parser's message
        raise RobotError(
            f"{path}: cannot load this MJCF model ({str(exc).strip()}). If it is "
            "menagerie's Panda, point KGRL_MENAGERIE_PATH at an unmodified copy"
        ) from None


def build_scene(layout: PaperLayout | None = None, pen: PenConfig = PenConfig()) -> Scene:
    """Compile the scene for ``layout`` (the paper's pose and size)."""
    layout = layout or PaperLayout()
    spec = _load_spec(ASSETS / "scene.xml")
    panda = _load_spec(panda_xml())
    for b in panda.bodies:
        if b.name.startswith("link") and b.name != "link0":
            b.gravcomp = 1.0
    for g in panda.geoms:
        g.contype, g.conaffinity = 0, 0
    for s in panda.sites:
        s.group = 4  # hidden in renders (menagerie's red attachment_site)
    _add_pen(panda.body("link7"), pen)
    frame = spec.worldbody.add_frame(pos=[0, 0, 0])
    spec.attach(panda, frame=frame, prefix=PREFIX)
    paper = spec.body("paper")
    paper.pos = [layout.center[0], layout.center[1], 0.0]
    paper.quat = [np.cos(layout.yaw / 2), 0, 0, np.sin(layout.yaw / 2)]
    hw, hh = layout.width / 2, layout.height / 2
    spec.geom("paper_collision").size = [hw + 0.01, hh + 0.01, 0.0005]
    spec.geom("paper_visual").size = [hw, hh, 0.01]
    spec.camera("top").pos = [
        layout.center[0],
        layout.center[1],
        0.55 * max(layout.width, layout.height) / np.tan(np.radians(15)) + 0.0,
    ]
    try:
        model = spec.compile()
    except Exception as exc:  # mujoco raises ValueError with the compiler's message
        raise RobotError(f"cannot compile the drawing scene: {exc}") from None
    model.body_gravcomp[model.body(PREFIX + "pen").id] = 1.0
    model.body_gravcomp[model.body(PREFIX + "pen_mount").id] = 1.0
    jid = [model.joint(n).id for n in ARM_JOINTS]
    pen_j = model.joint(PREFIX + "pen_slide").id
    return Scene(
        model=model,
        layout=layout,
        pen=pen,
        arm_qpos=np.array([model.jnt_qposadr[j] for j in jid]),
        arm_dof=np.array([model.jnt_dofadr[j] for j in jid]),
        arm_act=np.array([model.actuator(n).id for n in ARM_JOINTS]),
        pen_dof=int(model.jnt_dofadr[pen_j]),
        pen_qpos=int(model.jnt_qposadr[pen_j]),
        tip_geom=model.geom(PREFIX + "pen_tip").id,
        paper_geom=model.geom("paper_collision").id,
        pen_site=model.site(PREFIX + "pen_site").id,
    )


__all__ = ["PenConfig", "Scene", "build_scene", "HOME", "ARM_JOINTS", "ASSETS", "PREFIX"]
