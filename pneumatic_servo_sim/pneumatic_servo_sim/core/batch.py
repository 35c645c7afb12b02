"""
Many independent rigs stepped together, for Monte-Carlo comparison studies.

:class:`BatchPlant` holds N plants as rows of one state array and one packed-parameter
array and advances them with the same compiled :func:`etdrk4.advance` that
:class:`plant.NonlinearPlant` uses, in a numba ``prange`` loop over the rows (the rows
share nothing, so the threads need no synchronisation and the result does not depend on
the thread count). Row i is bit-identical to a ``NonlinearPlant(parameters[i],
seed=seeds[i])`` driven by the same commands (test_batch.py checks this).

Why rows of a compiled loop rather than numpy arrays over the batch: the model has
branches per plant (valve side, flow regime, stick or slip, contact), which array code
would evaluate on every branch, and the integrator's fixed step per plant keeps each row's
cost bounded; one compiled loop per row does only the work each plant needs.
"""

import dataclasses
import os

import numba
from numba import njit, prange
import numpy as np

from .etdrk4 import advance
from .layout import N_STATE, P_TAU, pack_parameters, S_ACC, S_PA, S_PB, S_T, S_V, S_Y
from .plant import check_step_arguments, initial_state
from .rig_parameters import RigParameters
from .sensor import make_sensors


# numba's OpenMP layer keeps idle workers spinning, which on a shared machine makes the
# batch slower than one thread (docs/simulator.md); the workqueue layer sleeps instead.
# An explicit NUMBA_THREADING_LAYER still wins.
if 'NUMBA_THREADING_LAYER' not in os.environ:
    numba.config.THREADING_LAYER = 'workqueue'


@njit(cache=True, parallel=True)
def advance_batch(states, packed, commands, dt):
    """Advance every row of ``states`` by ``dt`` with its own command and parameters."""
    for i in prange(states.shape[0]):
        advance(states[i], packed[i], commands[i], dt)


@dataclasses.dataclass(frozen=True)
class BatchSample:
    """
    True states of all plants at one instant; every field is an array of shape (N,).

    Same meaning and units as :class:`base.PlantSample`.
    """

    t: np.ndarray
    position: np.ndarray
    velocity: np.ndarray
    acceleration: np.ndarray
    pressure_a: np.ndarray
    pressure_b: np.ndarray


class BatchPlant:
    """
    N independent nonlinear rigs, each with its own parameters, seed and command.

    Args:
        parameters: sequence of N :class:`RigParameters`.
        seeds: sequence of N sensor seeds (as for ``NonlinearPlant(seed=...)``).
        positions: initial positions, m (scalar or N values; default mid-stroke).

    Attributes:
        parameters: tuple of the N :class:`RigParameters`.
        position_sensors: the N position sensors; ``pressure_sensors``: N (A, B) pairs.

    """

    def __init__(self, parameters, seeds, positions=None):
        parameters = tuple(parameters)
        seeds = list(seeds)
        if not parameters:
            raise ValueError('parameters must hold at least one RigParameters')
        if len(seeds) != len(parameters):
            raise ValueError(f'seeds must have one entry per plant: {len(seeds)} seeds for '
                             f'{len(parameters)} plants')
        for i, params in enumerate(parameters):
            if not isinstance(params, RigParameters):
                raise TypeError(f'parameters[{i}] must be RigParameters, got {type(params)!r}')
        self.parameters = parameters
        self._packed = np.ascontiguousarray([pack_parameters(p) for p in parameters])
        sensors = [make_sensors(p, s) for p, s in zip(parameters, seeds)]
        self.position_sensors = [s[0] for s in sensors]
        self.pressure_sensors = [s[1] for s in sensors]
        self._states = np.zeros((len(parameters), N_STATE))
        if positions is None:
            positions = [0.5 * p.stroke for p in parameters]
        self.reset(positions)

    def __len__(self):
        return self._states.shape[0]

    @property
    def states(self):
        """Copy of the (N, N_STATE) state array (layout: ``plant.STATE_NAMES``)."""
        return self._states.copy()

    def _per_plant(self, values, name):
        try:
            return np.broadcast_to(np.asarray(values, dtype=float), (len(self),))
        except ValueError:
            raise ValueError(f'{name} must be a scalar or {len(self)} values, '
                             f'got shape {np.shape(values)}') from None

    def reset(self, positions, velocities=0.0):
        """Place every carriage (positions, velocities: scalar or N values), time 0."""
        positions = self._per_plant(positions, 'positions')
        velocities = self._per_plant(velocities, 'velocities')
        for i in range(len(self)):
            self._states[i] = initial_state(self._packed[i], float(positions[i]),
                                            float(velocities[i]))

    def step(self, commands, dt):
        """Integrate all plants ``dt`` s, plant i with ``commands[i]`` (V from centre) held."""
        commands = np.ascontiguousarray(commands, dtype=float)
        if commands.shape != (len(self),):
            raise ValueError(f'commands must have shape ({len(self)},), got {commands.shape}')
        dt = float(dt)
        check_step_arguments(commands, dt, self._packed[:, P_TAU])
        advance_batch(self._states, self._packed, commands, dt)

    def true_samples(self):
        """Return the true states of all plants as :class:`BatchSample`."""
        s = self._states
        return BatchSample(t=s[:, S_T].copy(), position=s[:, S_Y].copy(),
                           velocity=s[:, S_V].copy(), acceleration=s[:, S_ACC].copy(),
                           pressure_a=s[:, S_PA].copy(), pressure_b=s[:, S_PB].copy())

    def measure(self):
        """Return the N measured positions (m), each through its plant's own sensor."""
        return np.array([sensor.measure(y)
                         for sensor, y in zip(self.position_sensors, self._states[:, S_Y])])

    def measure_pressures(self):
        """Return measured chamber pressures as an (N, 2) array (Pa, columns A and B)."""
        return np.array([(a.measure(s[S_PA]), b.measure(s[S_PB]))
                         for (a, b), s in zip(self.pressure_sensors, self._states)])
