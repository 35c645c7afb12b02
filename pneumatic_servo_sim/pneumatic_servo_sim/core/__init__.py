"""Plant core of the pneumatic servo simulator: numpy/scipy only, no ROS."""

from .base import Plant, PlantSample
from .linear import LinearPlant
from .sensor import PositionSensor

__all__ = ['LinearPlant', 'Plant', 'PlantSample', 'PositionSensor']
