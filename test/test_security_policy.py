"""The shipped SROS2 policy (config/sros2/rig_policy.xml): who may command the valve.

The policy is not enforced here (no sros2 in the registry environment); what it says is
checked: only the controller's enclave may publish valve_command, the rig driver takes it,
and every loop topic it names is one the messages and nodes really use.
"""

import pathlib
import xml.etree.ElementTree as ET

ROOT = pathlib.Path(__file__).resolve().parents[1]
POLICY = ROOT / 'pneumatic_servo_bringup' / 'config' / 'sros2' / 'rig_policy.xml'
#: The loop's topics (docs/design.md) and the standard ones every node uses.
KNOWN_TOPICS = {'measurement', 'reference', 'valve_command', 'controller_state',
                'tracking_error', 'diagnostics', 'rosout', 'parameter_events',
                '~/transition_event'}


def _rules():
    """Return {(enclave, kind, permission): set of names} from the policy."""
    rules = {}
    for enclave in ET.parse(POLICY).getroot().iter('enclave'):
        for group in enclave.iter():
            for permission in ('publish', 'subscribe', 'reply', 'request', 'execute', 'call'):
                if group.get(permission) == 'ALLOW':
                    names = {child.text for child in group}
                    key = (enclave.get('path'), group.tag, permission)
                    rules.setdefault(key, set()).update(names)
    return rules


def test_only_the_controller_may_publish_valve_command():
    rules = _rules()
    publishers = {enclave for (enclave, kind, perm), names in rules.items()
                  if kind == 'topics' and perm == 'publish' and 'valve_command' in names}
    assert publishers == {'/pneumatic_servo/absmc_controller'}
    assert 'valve_command' in rules[('/pneumatic_servo/rig_driver', 'topics', 'subscribe')]


def test_calibration_and_lifecycle_only_from_the_operator():
    rules = _rules()
    assert rules[('/pneumatic_servo/rig_driver', 'actions', 'execute')] == {'~/calibrate'}
    callers = {enclave for (enclave, kind, perm), names in rules.items()
               if perm in ('request', 'call')
               and names & {'rig_driver/calibrate', 'rig_driver/change_state'}}
    assert callers == {'/pneumatic_servo/operator'}


def test_every_topic_named_is_one_the_loop_uses():
    rules = _rules()
    named = set().union(*(names for (_, kind, _), names in rules.items() if kind == 'topics'))
    assert named <= KNOWN_TOPICS, named - KNOWN_TOPICS
    # and each enclave's node is one of the graph's
    from pneumatic_servo_bringup.graph import CONTROL_SIDE, RIG_DRIVER
    nodes = {node.name for node in CONTROL_SIDE + (RIG_DRIVER,)} | {'operator'}
    profiles = {p.get('node') for p in ET.parse(POLICY).getroot().iter('profile')}
    assert profiles == nodes
