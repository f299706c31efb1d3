"""Recording demonstrations in a browser page: ``kgrl record`` (:mod:`kgrl.record.server`),
saved as they are drawn (:mod:`kgrl.record.session`)."""

from kgrl.record.session import RecordSession, Stroke

__all__ = ["RecordSession", "Stroke"]
