"""Third-order linear plant of the paper's eq. 2, discretised exactly."""

import math

import numpy as np
import scipy.linalg

from .base import Plant, PlantSample
from .sensor import PositionSensor


class LinearPlant(Plant):
    """
    Linear pneumatic axis, paper eq. 2, with end stops and valve saturation.

    Model::

        x1' = x2,   x2' = x3,   x3' = a1 x1 + a2 x2 + a3 x3 + g u,   y = x1

    with ``g = 1/b``. Defaults are the physical linearisation at mid-stroke for a 2 kg moving
    mass (reference notes, plant_and_baselines.md §2.1 and §4.4): ``a1 = 0`` (no position
    stiffness), ``a2 = -1217 1/s^2`` (omega_n = 34.9 rad/s), ``a3 = -30 1/s`` (viscous
    friction over mass), ``g = 1458 m s^-3 V^-1``; the steady velocity per volt is
    ``g/|a2| = 1.2 m/s/V``.

    The state is propagated by the exact zero-order-hold discretisation (matrix exponential,
    cached per ``dt``), so the only approximation is the held input.

    End stops: after each step, a position outside ``stroke`` is set to the bound and the
    velocity and acceleration are zeroed (a perfectly plastic stop). This is checked at the
    sample instants only; it exists to keep runaway runs physical, not to model cushions.

    Input saturation: ``u`` is clipped to ``[-u_limit, u_limit]`` (the valve's 0-10 V range
    is +-5 V about the centre) before it is applied. ``u_offset`` models a valve null offset
    (the spool's true centre is at ``-u_offset`` V): the model sees the clipped command plus
    ``u_offset``; it is 0 by default and exists to test what adaptation does about bias.

    Args:
        a1: 1/s^3. a2: 1/s^2. a3: 1/s. g: m s^-3 V^-1 (must be > 0).
        stroke: (lower, upper) end stops, m.
        u_limit: valve saturation, V from centre.
        u_offset: valve null offset, V (default 0).
        sensor: a :class:`PositionSensor`; by default the 12-bit, 0.05 mm noise sensor
            seeded with ``seed``.
        seed: seed of the default sensor's random generator.

    """

    name = 'linear'

    def __init__(self, a1=0.0, a2=-1217.0, a3=-30.0, g=1458.0, stroke=(0.0, 0.45),
                 u_limit=5.0, u_offset=0.0, sensor=None, seed=None):
        values = {'a1': a1, 'a2': a2, 'a3': a3, 'g': g, 'u_limit': u_limit,
                  'u_offset': u_offset}
        for key, value in values.items():
            if not math.isfinite(value):
                raise ValueError(f'{key} must be finite, got {value!r}')
        if g <= 0.0:
            raise ValueError(f'g must be > 0 m s^-3 V^-1 (sign of b known), got {g!r}')
        if u_limit <= 0.0:
            raise ValueError(f'u_limit must be > 0 V, got {u_limit!r}')
        if not stroke[1] > stroke[0]:
            raise ValueError(f'stroke must have upper > lower, got {stroke!r}')
        self.a1, self.a2, self.a3, self.g = float(a1), float(a2), float(a3), float(g)
        self.stroke = (float(stroke[0]), float(stroke[1]))
        self.u_limit = float(u_limit)
        self.u_offset = float(u_offset)
        self.sensor = sensor if sensor is not None else PositionSensor(rng=seed)
        self.a_matrix = np.array([[0.0, 1.0, 0.0],
                                  [0.0, 0.0, 1.0],
                                  [self.a1, self.a2, self.a3]])
        self.b_vector = np.array([0.0, 0.0, self.g])
        self._zoh_cache = {}
        self._x = np.zeros(3)
        self._t = 0.0

    def discretise(self, dt):
        """Return the exact ZOH pair (Ad, Bd) for step ``dt`` (cached per ``dt``)."""
        key = float(dt)
        pair = self._zoh_cache.get(key)
        if pair is None:
            augmented = np.zeros((4, 4))
            augmented[:3, :3] = self.a_matrix
            augmented[:3, 3] = self.b_vector
            phi = scipy.linalg.expm(augmented * key)
            pair = (phi[:3, :3].copy(), phi[:3, 3].copy())
            self._zoh_cache[key] = pair
        return pair

    def reset(self, position, velocity=0.0):
        """Place the carriage at ``position`` (m) at rest apart from ``velocity``; t = 0."""
        if not (math.isfinite(position) and math.isfinite(velocity)):
            raise ValueError(f'reset state must be finite, got {position!r}, {velocity!r}')
        self._x = np.array([float(position), float(velocity), 0.0])
        self._t = 0.0
        self._apply_end_stops()

    def step(self, u, dt):
        """Integrate over ``dt`` s with ``u`` (V from centre, clipped to the valve) held."""
        if not math.isfinite(u):
            raise ValueError(f'command u must be finite, got {u!r}')
        if not (math.isfinite(dt) and dt > 0.0):
            raise ValueError(f'dt must be finite and > 0 s, got {dt!r}')
        applied = min(max(float(u), -self.u_limit), self.u_limit) + self.u_offset
        ad, bd = self.discretise(dt)
        self._x = ad @ self._x + bd * applied
        self._t += dt
        self._apply_end_stops()

    def _apply_end_stops(self):
        lower, upper = self.stroke
        if self._x[0] < lower or self._x[0] > upper:
            self._x = np.array([min(max(self._x[0], lower), upper), 0.0, 0.0])

    def true_sample(self):
        """Return the true state; chamber pressures are not modelled (NaN)."""
        return PlantSample(t=self._t, position=float(self._x[0]),
                           velocity=float(self._x[1]), acceleration=float(self._x[2]))

    def measure(self):
        """Return the sensor's reading of the current position, m."""
        return self.sensor.measure(float(self._x[0]))
