"""Sensor models: what the controller sees of the carriage position and chamber pressures."""

import math

import numpy as np


class PositionSensor:
    """
    Position sensor: Gaussian noise, smooth linearity error, ADC quantisation, span clip.

    The measured value is ``Q(y + n + e_lin(y))`` clipped to the span, where
    ``n ~ N(0, noise_std^2)``, ``e_lin(y) = linearity_error * sin(pi * (y - y_lo) / L)`` and
    ``Q`` rounds to the nearest ADC code (reconstruction at the code's own value, so the
    quantisation error is zero-mean with variance ``lsb^2 / 12``).

    Args:
        noise_std: standard deviation of the electrical noise, m (default 0.05 mm).
        adc_bits: ADC resolution in bits over the span; ``None`` disables quantisation.
        span: (lower, upper) ends of the measurable range, m; L = upper - lower.
        linearity_error: amplitude of the smooth linearity error, m (0 = off).
        rng: a ``numpy.random.Generator``, or a seed for ``numpy.random.default_rng``.
            The same seed gives bit-identical measurements; ``None`` draws fresh entropy.

    """

    def __init__(self, noise_std=0.05e-3, adc_bits=12, span=(0.0, 0.45),
                 linearity_error=0.0, rng=None):
        lower, upper = (float(span[0]), float(span[1]))
        if not (math.isfinite(lower) and math.isfinite(upper) and upper > lower):
            raise ValueError(f'span must be finite with upper > lower, got {span!r}')
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f'noise_std must be finite and >= 0 m, got {noise_std!r}')
        if adc_bits is not None and (int(adc_bits) != adc_bits or not 1 <= adc_bits <= 32):
            raise ValueError(f'adc_bits must be an integer in [1, 32] or None, got {adc_bits!r}')
        if not math.isfinite(linearity_error):
            raise ValueError(f'linearity_error must be finite, got {linearity_error!r}')
        self.noise_std = float(noise_std)
        self.adc_bits = None if adc_bits is None else int(adc_bits)
        self.span = (lower, upper)
        self.linearity_error = float(linearity_error)
        if isinstance(rng, np.random.Generator):
            self.rng = rng
        else:
            self.rng = np.random.default_rng(rng)

    @property
    def lsb(self):
        """Quantisation step, m (0.0 when quantisation is off)."""
        if self.adc_bits is None:
            return 0.0
        return (self.span[1] - self.span[0]) / 2 ** self.adc_bits

    def measure(self, position):
        """
        Return one measurement of the true ``position`` (m).

        Exactly one normal variate is drawn per call, whatever the noise level, so two
        sensors with the same seed stay aligned sample for sample.
        """
        lower, upper = self.span
        noise = self.rng.standard_normal() * self.noise_std
        value = float(position) + noise
        if self.linearity_error != 0.0:
            value += self.linearity_error * math.sin(math.pi * (position - lower)
                                                     / (upper - lower))
        if self.adc_bits is not None:
            top_code = 2 ** self.adc_bits - 1
            code = min(max(round((value - lower) / self.lsb), 0), top_code)
            value = lower + code * self.lsb
        return min(max(value, lower), upper)


class PressureSensor:
    """
    Chamber pressure transducer: Gaussian noise, ADC quantisation, span clip.

    Measured value ``Q(p + n)`` clipped to ``[0, span]``, ``n ~ N(0, noise_std^2)``; ``Q``
    rounds to the nearest of ``2^adc_bits`` codes over the span (0 bits = no quantisation).
    Used by the [14] baseline (notes §3.4); noise default 500 Pa rms (notes §4.2 [RECON]).

    Args:
        noise_std: Pa. adc_bits: int >= 0. span: upper end of the range, Pa absolute.
        rng: ``numpy.random.Generator`` or seed. Exactly one normal variate per call.

    """

    def __init__(self, noise_std=500.0, adc_bits=12, span=1.0e6, rng=None):
        if not (math.isfinite(noise_std) and noise_std >= 0.0):
            raise ValueError(f'noise_std must be finite and >= 0 Pa, got {noise_std!r}')
        if int(adc_bits) != adc_bits or not 0 <= adc_bits <= 32:
            raise ValueError(f'adc_bits must be an integer in [0, 32], got {adc_bits!r}')
        if not (math.isfinite(span) and span > 0.0):
            raise ValueError(f'span must be > 0 Pa, got {span!r}')
        self.noise_std = float(noise_std)
        self.adc_bits = int(adc_bits)
        self.span = float(span)
        self.rng = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)

    def measure(self, pressure):
        """Return one measurement (Pa) of the true absolute ``pressure``."""
        value = float(pressure) + self.rng.standard_normal() * self.noise_std
        if self.adc_bits > 0:
            lsb = self.span / 2 ** self.adc_bits
            value = min(max(round(value / lsb), 0), 2 ** self.adc_bits - 1) * lsb
        return min(max(value, 0.0), self.span)


def make_sensors(params, seed):
    """
    Position sensor and the two pressure sensors of one rig, seeded from ``seed``.

    Three independent streams are spawned from ``numpy.random.SeedSequence(seed)``, so
    reading pressures never shifts the position noise.
    """
    streams = [np.random.default_rng(s) for s in np.random.SeedSequence(seed).spawn(3)]
    position = PositionSensor(noise_std=params.position_noise_std,
                              adc_bits=params.position_adc_bits or None,
                              span=(0.0, params.stroke),
                              linearity_error=params.position_linearity_error, rng=streams[0])
    pressures = tuple(PressureSensor(noise_std=params.pressure_noise_std,
                                     adc_bits=params.pressure_adc_bits,
                                     span=params.pressure_sensor_span, rng=rng)
                      for rng in streams[1:])
    return position, pressures
