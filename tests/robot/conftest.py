"""Fixtures for every robot test: the default robot description."""

from __future__ import annotations

import pytest

from robot import RobotDescription, load_robot_description


@pytest.fixture(scope="session")
def description() -> RobotDescription:
    return load_robot_description()
