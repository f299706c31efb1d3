"""robot — draw learned canvas trajectories with a Franka: simulated (MuJoCo) or real (libfranka).

canvas path → paper (:mod:`robot.mapping`) → MuJoCo scene with a spring-loaded pen
(:mod:`robot.scene`) → mink differential IK and joint position control
(:mod:`robot.control`) → ink contacts scored with the task's reward map (:mod:`robot.ink`)
→ PNG/MP4 (:mod:`robot.render`) and a Rerun recording (:mod:`robot.rerun_log`).

The policy driving the arm: :mod:`robot.loop` (closed loop / open loop, tick by tick, with
:mod:`robot.sim_executor`), :mod:`robot.disturb` (push, start, slip, lift),
:mod:`robot.robustness`. A real arm: :mod:`robot.franka` (connection, franky-sim),
:mod:`robot.deploy` and :mod:`robot.deploy_loop` (execution), :mod:`robot.deploy_report`.
"""

from robot.model import find_panda_dir, panda_xml

__all__ = ["find_panda_dir", "panda_xml"]
