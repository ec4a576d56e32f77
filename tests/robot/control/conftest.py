"""Fixtures for the controller tests."""

from __future__ import annotations

import pytest

import robot


@pytest.fixture(scope="session")
def description() -> robot.RobotDescription:
    return robot.load_robot_description()
