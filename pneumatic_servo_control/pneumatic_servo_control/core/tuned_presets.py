"""Gains found by the common tuning procedure (generated; do not edit by hand).

Regenerate with ``make tune`` (``python -m pneumatic_servo_bringup.tune --write``); the
procedure, its budget and its cost are described in that module. Empty until it has run:
the parameter defaults then fall back to the printed values.
"""

#: Procedure summary: tuning signal, rigs, budget, and the best cost per method.
TUNING = {}

#: Tuned live gains per controller type, as parameter values.
TUNED = {}
