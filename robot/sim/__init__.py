"""Simulation: an emulated Dynamixel chain on a pseudo-terminal and the climbing world behind it."""

from robot.sim._climbing import ClimbingModel
from robot.sim._emulator import EmulatedChain, Exchange
from robot.sim._grip_capacity import GripCapacity, GripCapacityModel, WeakHolds
from robot.sim._load_model import LoadModel

__all__ = [
    "ClimbingModel",
    "EmulatedChain",
    "Exchange",
    "GripCapacity",
    "GripCapacityModel",
    "LoadModel",
    "WeakHolds",
]
