"""robot — draw learned canvas trajectories with a Franka: simulated (MuJoCo) or real (libfranka).

canvas path → paper (:mod:`robot.scene.mapping`) → MuJoCo scene with a spring-loaded pen
(:mod:`robot.scene.build`) → mink differential IK and joint position control
(:mod:`robot.control.ik`) → ink contacts scored with the task's reward map (:mod:`robot.recording.ink`)
→ PNG/MP4 (:mod:`robot.recording.render`) and a Rerun recording (:mod:`robot.recording.rerun_log`).

The policy driving the arm: :mod:`robot.online.loop` (closed loop / open loop, tick by tick, with
:mod:`robot.online.sim`), :mod:`robot.online.disturb` (push, start, slip, lift),
:mod:`robot.jobs.robustness`. A real arm: :mod:`robot.arm.connection` (connection, franky-sim),
:mod:`robot.arm.execute` and :mod:`robot.arm.closed_loop` (execution), :mod:`robot.arm.report`.
"""

from robot.scene.model import find_panda_dir, panda_xml

__all__ = ["find_panda_dir", "panda_xml"]
