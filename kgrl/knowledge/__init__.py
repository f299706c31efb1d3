"""Human skill knowledge (paper §3, §4.1): demos → DTW → ProMPs → time stages → knowledge policy.

| module | what |
|---|---|
| :mod:`~kgrl.knowledge.dtw` | DTW alignment of the demonstrations (eq. 1) |
| :mod:`~kgrl.knowledge.promp` | per-dimension ProMPs (eq. 2–3) |
| :mod:`~kgrl.knowledge.stages` | time stages (eq. 4–5) |
| :mod:`~kgrl.knowledge.extract` | :class:`Knowledge`: the whole extraction, the knowledge policy (eq. 6) |
| :mod:`~kgrl.knowledge.cones` | exploration cones (eq. 7–9) |
| :mod:`~kgrl.knowledge.sampling` | sampled states over the task space (§4.1) |

Everything here is a function of the demonstrations and the canvas size, never of the
reward map or the standard trajectory.
"""

from kgrl.knowledge.cones import ConeConfig, cone_actions, project_to_cone, rotate, unit
from kgrl.knowledge.dtw import align_demos, medoid_index
from kgrl.knowledge.extract import Knowledge, KnowledgeConfig, extract_knowledge
from kgrl.knowledge.promp import ProMP
from kgrl.knowledge.sampling import SamplingConfig, sample_task_space
from kgrl.knowledge.stages import TimeStages, segment_stages

__all__ = [
    "ConeConfig",
    "cone_actions",
    "project_to_cone",
    "rotate",
    "unit",
    "align_demos",
    "medoid_index",
    "Knowledge",
    "KnowledgeConfig",
    "extract_knowledge",
    "ProMP",
    "SamplingConfig",
    "sample_task_space",
    "TimeStages",
    "segment_stages",
]
