"""robot — draw learned canvas trajectories with a simulated Franka Emika Panda.

canvas path → paper (:mod:`robot.mapping`) → MuJoCo scene with a spring-loaded pen
(:mod:`robot.scene`) → mink differential IK and joint position control
(:mod:`robot.control`) → ink contacts scored with the task's reward map (:mod:`robot.ink`)
→ PNG/MP4 (:mod:`robot.render`) and a Rerun recording (:mod:`robot.rerun_log`).
"""

from robot.model import find_panda_dir, panda_xml

__all__ = ["find_panda_dir", "panda_xml"]
