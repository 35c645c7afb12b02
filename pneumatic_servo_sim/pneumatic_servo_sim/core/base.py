"""Interface every plant (linear, nonlinear, hardware stand-in) implements."""

import abc
import dataclasses
import math


@dataclasses.dataclass(frozen=True)
class PlantSample:
    """
    True plant state at one instant (SI units; NaN where the model has no such quantity).

    Attributes:
        t: plant time, s.
        position: carriage position x1, m (0 at the A-end of the stroke).
        velocity: x2, m/s.
        acceleration: x3, m/s^2.
        pressure_a: chamber A absolute pressure, Pa.
        pressure_b: chamber B absolute pressure, Pa.

    """

    t: float
    position: float
    velocity: float
    acceleration: float
    pressure_a: float = math.nan
    pressure_b: float = math.nan


class Plant(abc.ABC):
    """
    A sampled pneumatic axis driven by a valve voltage held over each interval.

    The command ``u`` is always in volts relative to the 5 V valve centre
    (``u = u_V - 5``, so ``u > 0`` moves the carriage towards +y). Measurements go through
    the plant's own sensor and its own seeded random generator, so a run is reproducible
    from the seed alone.
    """

    name = 'plant'

    @abc.abstractmethod
    def reset(self, position, velocity=0.0):
        """Place the carriage at ``position`` (m) with ``velocity`` (m/s), time 0."""

    @abc.abstractmethod
    def step(self, u, dt):
        """Integrate over ``dt`` seconds with the command ``u`` (V from centre) held."""

    @abc.abstractmethod
    def true_sample(self):
        """Return the current true state as a :class:`PlantSample`."""

    @abc.abstractmethod
    def measure(self):
        """Return the measured position (m) of the current state through the sensor."""
