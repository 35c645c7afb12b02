"""
The rig driver's safety envelope: what a valve command must be to reach the valve.

The envelope is the driver's, not the controller's: anyone on the DDS domain can publish
``valve_command``, so every command is checked here whoever sent it (the controller, a
replay, ``ros2 topic pub``). A command is applied only when

- its voltage is a finite number (NaN, +-inf refused; a non-finite command also latches a
  fault: it is a broken commander, not a late one);
- its voltage relative to the nominal centre (``ValveCommand.CENTRE``, 5 V) lies within
  ``[u_min, u_max]`` (``safety.u_min`` / ``safety.u_max``, by default the controller's own
  +-2 V). A command outside is **refused, not clipped**: a clipped 10 V would still be the
  most the envelope allows, held for as long as the foreign commander goes on, while a
  refused one leaves the valve as the last valid command set it, and the command timeout
  centres it when no valid command follows;
- its stamp (the stamp of the measurement it answers) is not older than ``max_age_ns``
  against the driver's latest published sample, and not newer than that sample (no
  command can answer a sample that was not taken).

Refusals are counted per kind (:attr:`CommandEnvelope.refused`) for the diagnostics. The
live parameters that would widen what the rig may do are guarded by
:func:`widening_changes`: while the driver is active they are refused with the reason.

Pure Python, no ROS: tested with plain numbers.
"""

import math

#: Refusal kinds, as counted in :attr:`CommandEnvelope.refused`.
NON_FINITE, OUT_OF_ENVELOPE, STALE, FUTURE, INACTIVE = (
    'non_finite', 'out_of_envelope', 'stale', 'future_stamp', 'inactive')
REFUSALS = (NON_FINITE, OUT_OF_ENVELOPE, STALE, FUTURE, INACTIVE)
#: Rounding allowance on the limits, V (a controller clipped at exactly u_max passes).
_TOLERANCE = 1e-9


class CommandEnvelope:
    """
    Limits every valve command is checked against (see the module docstring).

    Args:
        u_min, u_max: command limits relative to ``nominal_centre``, V (u_min < 0 < u_max).
        max_age_ns: oldest stamp accepted, ns behind the latest sample's stamp (> 0).
        nominal_centre: the centre commands are given about, V.

    Attributes:
        refused: {kind: count} of refused commands.
        last_refusal: (kind, voltage, message) of the latest refusal, or None.

    """

    def __init__(self, u_min, u_max, max_age_ns, nominal_centre=5.0):
        if not (math.isfinite(u_min) and math.isfinite(u_max) and u_min < 0.0 < u_max):
            raise ValueError(f'command envelope needs u_min < 0 < u_max, got [{u_min!r}, '
                             f'{u_max!r}] V')
        if not max_age_ns > 0:
            raise ValueError(f'maximum command age {max_age_ns!r} ns must be > 0')
        self.u_min, self.u_max = float(u_min), float(u_max)
        self.max_age_ns = int(max_age_ns)
        self.nominal_centre = float(nominal_centre)
        self.refused = dict.fromkeys(REFUSALS, 0)
        self.last_refusal = None

    @property
    def volts_range(self):
        """Return the absolute valve-command range ``(low, high)`` the envelope allows, V."""
        return self.nominal_centre + self.u_min, self.nominal_centre + self.u_max

    def check(self, voltage, stamp_ns, latest_sample_ns):
        """
        Return None when the command may be applied, else the refusal's kind (counted).

        ``latest_sample_ns`` is the stamp of the driver's latest published sample (None
        before the first: every command is then stale).
        """
        kind, message = self._verdict(voltage, stamp_ns, latest_sample_ns)
        if kind is not None:
            self.refuse(kind, voltage, message)
        return kind

    def refuse(self, kind, voltage, message):
        """Count a refusal of ``kind`` (also one decided by the caller: ``INACTIVE``)."""
        self.refused[kind] += 1
        self.last_refusal = (kind, voltage, message)

    def _verdict(self, voltage, stamp_ns, latest_sample_ns):
        if not isinstance(voltage, (int, float)) or not math.isfinite(voltage):
            return NON_FINITE, f'valve command {voltage!r} V is not a finite number'
        u = voltage - self.nominal_centre
        if not self.u_min - _TOLERANCE <= u <= self.u_max + _TOLERANCE:
            low, high = self.volts_range
            return OUT_OF_ENVELOPE, (f'valve command {voltage:.6g} V is outside the envelope '
                                     f'[{low:g}, {high:g}] V')
        if latest_sample_ns is None:
            return STALE, 'valve command before the first sample'
        age = latest_sample_ns - stamp_ns
        if age > self.max_age_ns:
            return STALE, (f'valve command stamped {age * 1e-9:.4g} s before the latest sample '
                           f'(at most {self.max_age_ns * 1e-9:g} s)')
        if age < 0:
            return FUTURE, (f'valve command stamped {-age * 1e-9:.4g} s after the latest '
                            'sample (it answers no sample taken)')
        return None, ''

    def figures(self):
        """Refusal counts for the diagnostics, keyed ``refused_<kind>``."""
        return {f'refused_{kind}': count for kind, count in self.refused.items()}


#: Live parameters whose change moves what the rig may do (the whole calibration: a new
#: mapping moves the soft limits in volts), compared as a set.
CALIBRATION_PARAMETERS = ('calibration.offset', 'calibration.scale', 'calibration.direction')


def widening_changes(current, proposed):
    """
    Name each change of ``proposed`` over ``current`` that widens what the rig may do.

    Returns one message per such change; empty when the change only narrows (or changes
    nothing).

    The soft limits widen when ``limits.position_min`` falls or ``limits.position_max``
    rises; any calibration change counts (it remaps the limits onto the potentiometer).
    Read-only parameters (``safety.*``, the backend's settings) cannot change at all.
    """
    problems = []
    if proposed['limits.position_min'] < current['limits.position_min']:
        problems.append(f"limits.position_min {current['limits.position_min']:g} -> "
                        f"{proposed['limits.position_min']:g} m widens the soft limits")
    if proposed['limits.position_max'] > current['limits.position_max']:
        problems.append(f"limits.position_max {current['limits.position_max']:g} -> "
                        f"{proposed['limits.position_max']:g} m widens the soft limits")
    for name in CALIBRATION_PARAMETERS:
        if proposed[name] != current[name]:
            problems.append(f'{name} {current[name]!r} -> {proposed[name]!r} changes the '
                            'calibration')
    return problems
