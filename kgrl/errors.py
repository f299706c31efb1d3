"""Error hierarchy: one root, specific subclasses whose messages say what was expected."""

from __future__ import annotations


class KgrlError(Exception):
    """Root of every error kgrl raises on purpose."""


class DemoFileError(KgrlError):
    """A demonstration or path file is missing, malformed or out of range."""


class ConfigError(KgrlError):
    """A configuration value is out of its valid range.

    Attributes:
        field: the dataclass field at fault, when one is (the CLI turns it into the option's
            name, e.g. ``epochs`` of ``BCConfig`` → ``--bc-epochs``).
    """

    def __init__(self, message: str, field: str | None = None):
        super().__init__(message)
        self.field = field


class RunFolderError(KgrlError):
    """A run folder is missing, incomplete or was made with another config."""


class RobotError(KgrlError):
    """The robot side cannot be set up (model not found, layout unreachable, ...)."""


__all__ = ["KgrlError", "DemoFileError", "ConfigError", "RunFolderError", "RobotError"]
