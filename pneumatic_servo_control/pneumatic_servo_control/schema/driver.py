"""Parameters of the rig driver (the plant side on the real valve and potentiometer)."""

from pneumatic_servo_control.schema.spec import live, read_only

#: I/O backends of the rig driver (``pneumatic_servo_sim.hardware``).
BACKENDS = ('iio', 'serial', 'nidaqmx')
#: NI-DAQmx input terminal configurations the driver accepts.
TERMINAL_CONFIGURATIONS = ('RSE', 'NRSE', 'DIFF', 'PSEUDO_DIFF', 'DEFAULT')

#: Parameters of the rig driver, described once (descriptors, validation, docs).
DRIVER_PARAMETERS = (
    read_only('backend', 'string', 'serial', '', "I/O backend: 'iio' (Linux IIO ADC/DAC via "
              "sysfs), 'serial' (microcontroller I/O board, docs/serial_protocol.md) or "
              "'nidaqmx' (NI-DAQmx device; needs NI's nidaqmx package and driver)",
              choices=BACKENDS),
    read_only('period', 'double', 0.01, 's', 'Sampling period on the steady clock', 1e-3, 1.0),
    read_only('duration', 'double', 0.0, 's', 'Run length; 0 runs until stopped', 0.0, 1e6),
    read_only('exit_when_done', 'bool', True, '', 'Stop the process when the run is over'),
    read_only('start.subscribers', 'integer', 0, '', 'Before the first sample, wait until this '
              'many subscribers of measurement and a publisher of valve_command are matched '
              '(0: start at once); the valve stays centred meanwhile', 0, 100),
    read_only('start.timeout', 'double', 30.0, 's', 'Longest wait for them (then start '
              'anyway, with a warning)', 0.0, 3600.0),
    read_only('command_timeout', 'double', 0.05, 's', 'With no command for this long the '
              'valve goes to its centre (until the next command)', 1e-3, 10.0),
    read_only('valve.centre', 'double', 5.0, 'V', 'Valve voltage of the closed centre (the '
              "rig's null; the MPYE's nominal is 5 V)", 0.0, 10.0),
    read_only('valve.u_min', 'double', 0.0, 'V', 'Lowest valve voltage ever written', 0.0,
              10.0),
    read_only('valve.u_max', 'double', 10.0, 'V', 'Highest valve voltage ever written', 0.0,
              10.0),
    read_only('safety.u_min', 'double', -2.0, 'V', 'Envelope: lowest valve command accepted, '
              'relative to the nominal 5 V centre (a command below it is refused, not '
              "clipped); the controller's limits.u_min by default", -5.0, 0.0),
    read_only('safety.u_max', 'double', 2.0, 'V', 'Envelope: highest valve command accepted, '
              'relative to the nominal 5 V centre (a command above it is refused, not '
              "clipped); the controller's limits.u_max by default", 0.0, 5.0),
    read_only('safety.max_command_age', 'double', 0.05, 's', 'Envelope: a command stamped '
              "longer than this before the driver's latest sample is refused (stale)",
              1e-3, 10.0),
    read_only('safety.position_min', 'double', 0.005, 'm', 'Envelope: the lowest '
              'limits.position_min may ever be set to', -1.0, 1.0),
    read_only('safety.position_max', 'double', 0.445, 'm', 'Envelope: the highest '
              'limits.position_max may ever be set to', -1.0, 1.0),
    read_only('safety.centre_retry_time', 'double', 0.2, 's', 'A latched fault whose valve '
              'centring is not acknowledged retries it every sample for this long, then the '
              "driver stops all traffic to the device (the serial board's watchdog then "
              'centres the valve)', 0.0, 10.0),
    live('calibration.offset', 'double', 0.0, 'V', 'Potentiometer voltage at y = 0 (the '
         'A-end stop; calibration.* change only while the driver is inactive)', -100.0,
         100.0),
    live('calibration.scale', 'double', 0.045, 'm/V', 'Carriage metres per potentiometer '
         'volt (> 0; the sign is calibration.direction)', 1e-6, 100.0),
    live('calibration.direction', 'integer', 1, '', '+1 when the voltage rises towards the '
         'B-end, -1 when the potentiometer is wired the other way', -1, 1),
    live('limits.position_min', 'double', 0.005, 'm', 'Soft limit: a position below it '
         'centres the valve and latches a fault (within the safety envelope; lowered only '
         'while the driver is inactive)', -1.0, 1.0),
    live('limits.position_max', 'double', 0.445, 'm', 'Soft limit: a position above it '
         'centres the valve and latches a fault (within the safety envelope; raised only '
         'while the driver is inactive)', -1.0, 1.0),
    read_only('calibration.stroke', 'double', 0.45, 'm', 'Distance between the end stops '
              '(DGPL-25-450: 0.45 m)', 0.01, 10.0),
    read_only('calibration.drive', 'double', 0.8, 'V', 'Valve voltage from the centre that '
              'moves the carriage to the stops during calibration (beyond the valve\'s dead '
              'band: Festo\'s MPYE-5 passes 10 % flow at 0.69 V below, 0.86 V above)',
              0.01, 5.0),
    read_only('calibration.still_band', 'double', 0.01, 'V', 'The carriage is at rest when '
              'the potentiometer stays within this band ...', 1e-5, 1.0),
    read_only('calibration.still_time', 'double', 0.3, 's', '... for this long', 0.02, 10.0),
    read_only('calibration.phase_timeout', 'double', 10.0, 's', 'Each end must be reached '
              'within this time, or calibration fails (a fault latches)', 0.1, 600.0),
    read_only('iio.root', 'string', '/sys/bus/iio/devices', '', 'IIO sysfs root (tests point '
              'it at a fake tree)'),
    read_only('iio.adc_device', 'string', 'iio:device0', '', 'IIO device of the '
              'potentiometer ADC'),
    read_only('iio.adc_channel', 'integer', 0, '', 'ADC channel: in_voltageN_raw', 0, 255),
    read_only('iio.adc_gain', 'double', 1.0, '', 'Potentiometer volts per ADC-input volt '
              '(divider in front of the ADC; > 0, a reversed potentiometer is '
              'calibration.direction)', 1e-3, 1e3),
    read_only('iio.dac_device', 'string', 'iio:device1', '', 'IIO device of the valve DAC'),
    read_only('iio.dac_channel', 'integer', 0, '', 'DAC channel: out_voltageN_raw', 0, 255),
    read_only('iio.dac_gain', 'double', 1.0, '', 'Valve volts per DAC-output volt '
              '(amplifier in front of the valve; > 0, since a negative gain turns every '
              'voltage, the centre included, into DAC code 0)', 1e-3, 1e3),
    read_only('serial.port', 'string', '/dev/ttyACM0', '', 'Serial device of the I/O board '
              '(or the hil_emulator pty)'),
    read_only('serial.baudrate', 'integer', 921600, 'bit/s', 'Line speed (ignored by USB CDC '
              'and pseudo-terminals)', 1200, 20000000),
    read_only('serial.timeout', 'double', 0.008, 's', 'Wait this long for a reply before the '
              'transaction counts as failed', 1e-4, 1.0),
    read_only('serial.board_watchdog', 'double', 0.1, 's', 'The board centres the valve by '
              'itself after this long without a valid frame (sent at the handshake); 0 (off) '
              'is refused when the driver is activated', 0.0, 10.0),
    read_only('daqmx.ai_channel', 'string', 'Dev1/ai0', '', 'NI-DAQmx physical channel of '
              'the potentiometer'),
    read_only('daqmx.ao_channel', 'string', 'Dev1/ao0', '', 'NI-DAQmx physical channel of '
              'the valve (its range is set to [valve.u_min, valve.u_max])'),
    read_only('daqmx.terminal_config', 'string', 'RSE', '', 'Input terminal configuration',
              choices=TERMINAL_CONFIGURATIONS),
    read_only('daqmx.ai_min', 'double', 0.0, 'V', 'Lowest potentiometer voltage expected '
              '(input range)', -10.0, 10.0),
    read_only('daqmx.ai_max', 'double', 10.0, 'V', 'Highest potentiometer voltage expected '
              '(input range)', -10.0, 10.0),
    read_only('daqmx.timeout', 'double', 0.005, 's', 'Longest wait of one NI-DAQmx read or '
              'write before it counts as failed', 1e-4, 1.0),
    read_only('io.max_consecutive_errors', 'integer', 3, '', 'I/O failures in a row '
              'that latch a fault (single ones are counted and the sample skipped; reads '
              'and valve writes are counted apart)', 1, 1000),
    read_only('diagnostics.period', 'double', 1.0, 's', 'Publishing period of diagnostics',
              0.05, 60.0),
    read_only('realtime.priority', 'integer', 0, '', 'SCHED_FIFO priority of the sampling '
              'thread; 0 keeps normal scheduling (SCHED_FIFO needs CAP_SYS_NICE)', 0, 99),
    read_only('stats_file', 'string', '', '', 'Where to write the run statistics as JSON at '
              'shutdown (empty: nowhere)'),
)
