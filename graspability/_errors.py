"""The error a pipeline stage raises when the terrain cannot be scored (spec A1)."""

from __future__ import annotations


class TerrainError(ValueError):
    """A cloud that loads but cannot be scored: degenerate plane, nothing left to match, ...

    A sibling of :class:`graspability.PointCloudError` (both are ``ValueError``); the CLI
    prints either as ``limbero score: <file>: <reason>`` and exits with status 2.
    """
