"""Recording demonstrations in a browser page: ``kgrl record`` (:mod:`kgrl.record.server`),
of one stroke (:mod:`kgrl.record.session`) or of a whole drawing (:mod:`kgrl.record.drawing`,
its strokes assigned by :mod:`kgrl.record.assign`), saved as they are drawn; with ``--learn``
the page learns and draws the drawing too (:mod:`kgrl.record.learn`)."""

from kgrl.record.assign import AssignConfig, Assignment, assign_strokes
from kgrl.record.drawing import DrawingSession, recording_demos
from kgrl.record.session import RecordSession, Stroke

__all__ = [
    "RecordSession",
    "Stroke",
    "DrawingSession",
    "recording_demos",
    "AssignConfig",
    "Assignment",
    "assign_strokes",
]
