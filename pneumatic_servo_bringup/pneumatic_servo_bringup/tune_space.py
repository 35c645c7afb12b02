"""
The search space of :mod:`tune`, the same shape for every method.

Each method's gains and the estimator choices, and how a trial's parameters map onto a
complete parameter set.
"""

#: [16]'s model for the search: the nominal model every method uses (as in the presets).
NOMINAL_BONE16_MODEL = {'bone16.n2': 30.0, 'bone16.n1': 1217.0, 'bone16.n0': 0.0,
                        'bone16.m0': 1458.0}
#: Per method: [(parameter names set together, low, high)], all on a log scale.
SEARCH_SPACES = {
    'absmc': [(('gains.c1', 'gains.c2'), 10.0, 100.0), (('gains.c3',), 0.003, 0.3),
              (('gains.c4',), 0.001, 0.3), (('gains.beta2',), 1e-4, 100.0)],
    'ren11': [(('ren11.c1', 'ren11.c2', 'ren11.c3'), 5.0, 100.0),
              (('ren11.gamma',), 1e-4, 1e6), (('ren11.lambda',), 1e-16, 1e-2)],
    'ren12': [(('ren12.c1', 'ren12.c2', 'ren12.c3'), 5.0, 100.0),
              (('ren12.beta0', 'ren12.beta1', 'ren12.beta2'), 1e-4, 1e6),
              (('ren12.lambda',), 1e-2, 1e7)],
    'nguyen14': [(('nguyen14.omega',), 5.0, 100.0), (('nguyen14.ks2',), 0.1, 2.0),
                 (('nguyen14.delta',), 0.01, 10.0)],
    'bone16': [(('bone16.lambda',), 5.0, 100.0), (('bone16.ks1',), 1.0, 1e5),
               (('bone16.phi',), 1e-3, 100.0)],
    'boubakir21': [(('boubakir21.k0',), 2.0, 100.0), (('boubakir21.k',), 0.1, 1000.0),
                   (('boubakir21.eta0',), 1e-6, 1e8)],
}
#: Per estimator type: its own settings searched, (name, low, high) on a log scale or
#: (name, choices). The types searched are the model-based ones; ``kinematic_kf`` and ``hgo``
#: stay selectable but are not searched: with ABSMC's gains they gave 10-50 times the RMSE of
#: ``model_kf`` on the rig (docs/estimators.md), and the budget cannot spare them.
#: Ranges as docs/estimators.md measured them; sigma_y and lsb describe the sensor (fixed):
#: a Kalman filter's gain is set by the ratio of its process noises to them.
ESTIMATOR_SPACES = {
    'model_kf': [('estimator.jerk_noise', 1.0, 1e4)],
    'model_kf_disturbance': [('estimator.jerk_noise', 1.0, 1e4),
                             ('estimator.disturbance_noise', 1e-4, 1.0)],
    'eso': [('estimator.eso_bandwidth', 30.0, 120.0),
            ('estimator.eso_model_assisted', (True, False))],
}


def _suggest_setting(trial, entry):
    if len(entry) == 2:
        return trial.suggest_categorical(entry[0], list(entry[1]))
    return trial.suggest_float(entry[0], entry[1], entry[2], log=True)


def _clip(entry, value):
    if len(entry) == 2:
        return value
    return min(max(value, entry[1]), entry[2])


def estimator_types():
    """Return the types searched: those of :data:`ESTIMATOR_SPACES` the controller has."""
    from pneumatic_servo_control.schema.controller import ESTIMATOR_TYPES
    return [t for t in ESTIMATOR_SPACES if t in ESTIMATOR_TYPES]


def base_values(kind):
    """
    Start of the search: ABSMC's hand-tuned default, the baselines' printed values.

    Never the result of an earlier tuning, so that the procedure does not depend on it.
    """
    from pneumatic_servo_control.schema.controller import PAPER_VALUES, preset_values
    values = preset_values('default')
    values.update(PAPER_VALUES)
    values.update(NOMINAL_BONE16_MODEL)
    values['controller.type'] = kind
    return values


def searched_names(kind, values):
    """Return the names a tuned block holds: the gains, ``estimator.type`` and its settings."""
    names = [n for names, _, _ in SEARCH_SPACES[kind] for n in names]
    names.append('estimator.type')
    names += [entry[0] for entry in ESTIMATOR_SPACES.get(values['estimator.type'], ())]
    return names


def suggest(trial, kind, base):
    """Draw a trial's complete parameter set (the base with the searched values)."""
    values = dict(base)
    for names, low, high in SEARCH_SPACES[kind]:
        value = trial.suggest_float(names[0], low, high, log=True)
        for name in names:
            values[name] = value
    values['estimator.type'] = trial.suggest_categorical('estimator.type', estimator_types())
    for entry in ESTIMATOR_SPACES[values['estimator.type']]:
        values[entry[0]] = _suggest_setting(trial, entry)
    return values


def given_params(kind, base):
    """Return the base values as the trial's params (enqueued first), clipped to the box."""
    params = {names[0]: min(max(base[names[0]], low), high)
              for names, low, high in SEARCH_SPACES[kind]}
    params['estimator.type'] = base['estimator.type']
    for entry in ESTIMATOR_SPACES[base['estimator.type']]:
        params[entry[0]] = _clip(entry, base[entry[0]])
    return params


def values_of(kind, base, trial):
    """Return the tuned block (searched names only) of a finished trial."""
    values = dict(base)
    for names, _, _ in SEARCH_SPACES[kind]:
        for name in names:
            values[name] = trial.params[names[0]]
    values['estimator.type'] = trial.params['estimator.type']
    for entry in ESTIMATOR_SPACES[values['estimator.type']]:
        values[entry[0]] = trial.params[entry[0]]
    return {n: values[n] for n in searched_names(kind, values)}
