"""robot — draw learned canvas trajectories with a Franka: simulated (MuJoCo) or real (libfranka).

The robot layer, by concern, in pipeline order:

* :mod:`robot.scene` — menagerie's Panda, the canvas ↔ paper mapping, the MjSpec scene with
  a spring-loaded pen;
* :mod:`robot.control` — the motion plan (pen down, trace, pen up, travel), mink
  differential IK with joint position servos, the Franka's limits;
* :mod:`robot.online` — the policy driving the arm tick by tick (closed or open loop) on an
  :class:`~robot.online.executor.Executor`, disturbances, a run's policy as the arm uses it;
* :mod:`robot.recording` — ink contacts scored with the task's reward map, PNG/MP4, Rerun;
* :mod:`robot.arm` — a real arm through franky: connection, the one tracking loop, a
  recorded drawing, the closed loop, what the measured joints drew;
* :mod:`robot.jobs` — a drawing in simulation and the robustness benchmark, as folders;
* :mod:`robot.commands` — ``kgrl draw``, ``demo``, ``robustness``, ``franka-sim``, ``deploy``.

``robot`` imports :mod:`kgrl`; ``kgrl`` never imports ``robot``.
"""

from robot.scene.model import find_panda_dir, panda_xml

__all__ = ["find_panda_dir", "panda_xml"]
