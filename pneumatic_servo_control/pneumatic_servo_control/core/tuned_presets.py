"""Gains found by the common tuning procedure (generated; do not edit by hand).

Regenerate with ``make tune`` (``python -m pneumatic_servo_bringup.tune --write``); the
procedure, its budget and its cost are described in that module.
"""

#: Procedure summary: tuning signal, rigs, budget, and the cost per method (mm).
TUNING = {'procedure': {'signal': 'tuning sine, 100 mm, 0.4 Hz, 20 s, RMSE over [5, 20) s',
               'rigs': ['seed 900 nominal', 'seed 901 randomised'],
               'budget': 128,
               'rounds': 'start + 63 Sobol + 32 (10 %) + 32 (3 %)',
               'penalty_mm': 1000.0},
 'date': '2026-12-12',
 'cost_mm': {'absmc': {'given': 1.7031, 'tuned': 1.0782},
             'ren11': {'given': 1000.0, 'tuned': 1.2812},
             'ren12': {'given': 3.1263, 'tuned': 1.6363},
             'nguyen14': {'given': 5.5761, 'tuned': 2.9949},
             'bone16': {'given': 1000.0, 'tuned': 1.5947},
             'boubakir21': {'given': 44.841, 'tuned': 0.4417}}}

#: Tuned live gains per controller type, as parameter values.
TUNED = {'absmc': {'gains.c1': 100.00000000000004,
           'gains.c2': 100.00000000000004,
           'gains.c3': 0.05950765008370094,
           'gains.c4': 0.1288721199225124,
           'gains.beta2': 0.18037963479458244},
 'ren11': {'ren11.c1': 77.48464156200457,
           'ren11.c2': 77.48464156200457,
           'ren11.c3': 77.48464156200457,
           'ren11.gamma': 11.950340348879452,
           'ren11.lambda': 4.202036293531893e-10},
 'ren12': {'ren12.c1': 72.52146733971105,
           'ren12.c2': 72.52146733971105,
           'ren12.c3': 72.52146733971105,
           'ren12.beta0': 0.00111024245944553,
           'ren12.beta1': 0.00111024245944553,
           'ren12.beta2': 0.00111024245944553,
           'ren12.lambda': 0.8368748590908771},
 'nguyen14': {'nguyen14.omega': 87.80969287035003,
              'nguyen14.ks2': 1.59455427191715,
              'nguyen14.delta': 0.30644209708073117},
 'bone16': {'bone16.lambda': 75.08442935400411,
            'bone16.ks1': 773.6491880290283,
            'bone16.phi': 0.5090686294611644},
 'boubakir21': {'boubakir21.k0': 41.91501015266206,
                'boubakir21.k': 194.23074792988885,
                'boubakir21.eta0': 217.6316258571591}}
