"""The arm: UR5e kinematics (pure numpy) and the controller-facing world interface."""

from __future__ import annotations

from shapeservo.robot.interface import GroundTruthWorld, World

__all__ = ["GroundTruthWorld", "World"]
