"""
The valve's static flow curve against Festo's: the model's flow at 6 -> 5 bar, and its fit.

Festo's catalogue gives the MPYE-5's flow at 6 -> 5 bar (gauge) against the set-point
voltage, in % of the standard nominal flow q_nN = 700 l/min (catalogue MPYE 2006/03,
p. 1.5-5; digitised in ``config/mpye_flow_curve.csv``). The model's counterpart is the
flow through the open supply edge (P->A above 5 V, P->B below) with the spool at its set
point, the port held at 5 bar: ``rho_t C(x_s) p_1 psi(p_2 / p_1)`` through the kernel's own
functions (valve.py), so the test checks the code the plant runs.

``python -m pneumatic_servo_sim.valve_curve`` prints the model's curve against the
catalogue's for the default rig, and with ``--fit`` refits the opening characteristic
(overlap per side, rounded corner, series restriction, leakage, full-opening flow) by least
squares (scipy) and prints the values that ``config/rig_parameters.yaml`` holds.
"""

import argparse
import os

import numpy as np

from pneumatic_servo_sim.core import valve
from pneumatic_servo_sim.core.dynamics import valve_shape
from pneumatic_servo_sim.core.layout import (P_B, P_CLK, P_CMAX, P_DAC, P_RHO_T, P_RLAM,
                                             P_UOFF, pack_parameters)
from pneumatic_servo_sim.core.rig_parameters import default_parameters, find_parameter_file

CURVE_NAME = 'mpye_flow_curve.csv'
#: The catalogue's standard nominal flow, the 100 % of its curve: 700 l/min ANR, m^3/s.
CATALOGUE_NOMINAL_FLOW = 700e-3 / 60.0
#: Fitted parameters, in the order of :func:`fit`'s vector.
FIT_NAMES = ('spool_overlap', 'spool_overlap_asymmetry', 'spool_progressive_width',
             'port_restriction_ratio', 'leakage_fraction', 'nominal_flow')


def curve_path():
    """Path of the digitised catalogue curve (next to ``rig_parameters.yaml``)."""
    return os.path.join(os.path.dirname(find_parameter_file()), CURVE_NAME)


def load_curve(path=None):
    """Return ``(set-point volts, flow in % of q_nN)`` of the catalogue curve."""
    with open(path or curve_path(), encoding='utf-8') as stream:
        rows = [line.split(',') for line in stream
                if line.strip() and not line.startswith('#')]
    data = np.array(rows[1:], dtype=float)  # rows[0]: the column names
    return data[:, 0], data[:, 1]


def static_flow_percent(params, volts):
    """
    Return the model's static flow at the q_nN pressures (6 -> 5 bar), % of 700 l/min.

    Args:
        params: :class:`RigParameters` of the valve.
        volts: set-point voltages, 0-10 V (5 V = centre).

    """
    packed = pack_parameters(params)
    shape = valve_shape(packed)
    p_1, p_2 = params.nominal_flow_upstream, params.nominal_flow_downstream
    out = []
    for volt in np.atleast_1d(np.asarray(volts, dtype=float)):
        x_s = valve.spool_set_point(volt - valve.COMMAND_CENTRE, packed[P_UOFF],
                                    int(packed[P_DAC]))
        c_pa, _, c_pb, _ = valve.edge_conductances(x_s, shape, packed[P_CMAX], packed[P_CLK])
        conductance = c_pa if x_s >= 0.0 else c_pb
        mass_flow = valve.edge_mass_flow(p_1, p_2, conductance, packed[P_B], packed[P_RLAM],
                                         packed[P_RHO_T])
        out.append(100.0 * mass_flow / (params.reference_density * CATALOGUE_NOMINAL_FLOW))
    return np.array(out)


def rms_difference(params, path=None):
    """RMS of model minus catalogue over the curve's points, %-points."""
    volts, percent = load_curve(path)
    return float(np.sqrt(np.mean((static_flow_percent(params, volts) - percent) ** 2)))


def crossing(params, level, side):
    """Distance (V) from the centre where the model's flow first reaches ``level`` %."""
    distance = np.linspace(0.0, valve.COMMAND_HALF_SPAN, 5001)
    volts = valve.COMMAND_CENTRE + (distance if side == 'above' else -distance)
    flow = static_flow_percent(params, volts)
    return float(distance[np.argmax(flow >= level)]) if np.any(flow >= level) else None


def fit(path=None, base=None):
    """
    Least-squares fit of the opening characteristic to the catalogue curve.

    Returns:
        ``(RigParameters, residuals)``: ``base`` (default: the YAML defaults, DAC off for
        the fit's smoothness) with :data:`FIT_NAMES` fitted, and model minus catalogue at
        the curve's points (%-points) for the fitted rig with the DAC as in ``base``.

    """
    import scipy.optimize

    base = base or default_parameters()
    volts, percent = load_curve(path)

    def rig(x):
        d0, asym, width, ratio, leak, gain = x
        width = min(width, min(d / (1.0 - d) for d in (d0 - asym, d0 + asym)))
        return base.replace(spool_overlap=d0, spool_overlap_asymmetry=asym,
                            spool_progressive_width=width, port_restriction_ratio=ratio,
                            leakage_fraction=leak, nominal_flow=gain * CATALOGUE_NOMINAL_FLOW,
                            dac_bits=0)

    def residuals(x):
        return static_flow_percent(rig(x), volts) - percent

    start = (0.09, 0.02, 0.04, 0.8, 0.004, 1.0)
    result = scipy.optimize.least_squares(
        residuals, start, bounds=((0.02, 0.0, 1e-4, 0.0, 1e-4, 0.8),
                                  (0.3, 0.1, 0.3, 5.0, 0.05, 1.2)), x_scale='jac')
    fitted = rig(result.x).replace(dac_bits=base.dac_bits)
    return fitted, static_flow_percent(fitted, volts) - percent


def report(params, path=None):
    """Lines that compare ``params``'s static curve with the catalogue's."""
    volts, percent = load_curve(path)
    model = static_flow_percent(params, volts)
    lines = [f'{"V":>6} {"catalogue %":>12} {"model %":>8} {"diff":>6}']
    lines += [f'{v:6.3f} {c:12.3f} {m:8.3f} {m - c:+6.2f}'
              for v, c, m in zip(volts, percent, model)]
    lines.append(f'RMS difference {rms_difference(params, path):.3f} %-points, '
                 f'largest {np.max(np.abs(model - percent)):.3f} %-points')
    for level in (10.0, 50.0):
        lines.append(f'{level:g} % of q_nN at {crossing(params, level, "below"):.3f} V below / '
                     f'{crossing(params, level, "above"):.3f} V above the centre')
    lines.append('parameters: ' + ', '.join(f'{n} = {params[n]:.6g}' for n in FIT_NAMES))
    return lines


def main(argv=None):
    """Print the default valve's curve against the catalogue's, or (--fit) refit it."""
    parser = argparse.ArgumentParser(description=__doc__.split('\n\n')[0])
    parser.add_argument('--fit', action='store_true', help='refit the opening characteristic')
    args = parser.parse_args(argv)
    params = fit()[0] if args.fit else default_parameters()
    print('\n'.join(report(params)))


if __name__ == '__main__':
    main()
