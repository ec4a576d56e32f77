"""The robot core's exceptions: one root, so callers can catch everything the robot raises.

Colleagues add their own subclasses of :class:`RobotError` here or in their packages. Messages say
what was wrong and, where there is a finite set, list the valid choices.
"""

from __future__ import annotations


class RobotError(Exception):
    """Root of every error raised by the robot core."""


class ConfigError(RobotError, ValueError):
    """A robot description (TOML or constructor arguments) is invalid; the message says why."""


class UnreachableError(RobotError, ValueError):
    """A foot target cannot be reached: out of the workspace or past a joint limit (says which)."""


class StaticsError(RobotError, ValueError):
    """A statics problem is ill-posed (no stance feet, gravity in the support plane, ...)."""


class UnknownNameError(RobotError, KeyError):
    """A limb, joint or servo name is not in the description; the message lists the valid names."""

    def __str__(self) -> str:  # KeyError would quote the message
        return str(self.args[0]) if self.args else ""
