<?xml version="1.0" encoding="UTF-8"?>
<!--
  SROS2 access-control policy of the loop on the rig: one enclave per process, each allowed
  only the topics, services and actions its node uses. Only the controller's enclave may
  publish valve_command, so with security enforced no other process can command the valve;
  the operator's enclave may tune the controller and manage the rig driver.
  Generate the permissions with:
    ros2 security generate_artifacts -k KEYSTORE -p rig_policy.xml
  (docs/security.md, section 3). Names are relative to the root namespace.
-->
<policy version="0.2.0">
  <enclaves>
    <enclave path="/pneumatic_servo/absmc_controller">
      <profiles>
        <profile ns="/" node="absmc_controller">
          <topics publish="ALLOW">
            <topic>valve_command</topic>
            <topic>controller_state</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>measurement</topic>
            <topic>reference</topic>
            <topic>parameter_events</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/reset_estimates</service>
            <service>~/reset_fault</service>
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneumatic_servo/reference_generator">
      <profiles>
        <profile ns="/" node="reference_generator">
          <topics publish="ALLOW">
            <topic>reference</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>measurement</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneumatic_servo/rmse_evaluator">
      <profiles>
        <profile ns="/" node="rmse_evaluator">
          <topics publish="ALLOW">
            <topic>tracking_error</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>measurement</topic>
            <topic>reference</topic>
          </topics>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneumatic_servo/rig_driver">
      <profiles>
        <profile ns="/" node="rig_driver">
          <topics publish="ALLOW">
            <topic>measurement</topic>
            <topic>diagnostics</topic>
            <topic>rosout</topic>
            <topic>parameter_events</topic>
            <topic>~/transition_event</topic>
          </topics>
          <topics subscribe="ALLOW">
            <topic>valve_command</topic>
          </topics>
          <services reply="ALLOW">
            <service>~/reset_fault</service>
            <service>~/change_state</service>
            <service>~/get_state</service>
            <service>~/get_available_states</service>
            <service>~/get_available_transitions</service>
            <service>~/get_transition_graph</service>
            <service>~/describe_parameters</service>
            <service>~/get_parameter_types</service>
            <service>~/get_parameters</service>
            <service>~/list_parameters</service>
            <service>~/set_parameters</service>
            <service>~/set_parameters_atomically</service>
          </services>
          <actions execute="ALLOW">
            <action>~/calibrate</action>
          </actions>
        </profile>
      </profiles>
    </enclave>
    <enclave path="/pneumatic_servo/operator">
      <profiles>
        <profile ns="/" node="operator">
          <topics subscribe="ALLOW">
            <topic>measurement</topic>
            <topic>reference</topic>
            <topic>controller_state</topic>
            <topic>tracking_error</topic>
            <topic>diagnostics</topic>
            <topic>parameter_events</topic>
            <topic>rosout</topic>
          </topics>
          <topics publish="ALLOW">
            <topic>rosout</topic>
            <topic>parameter_events</topic>
          </topics>
          <services request="ALLOW">
            <service>absmc_controller/set_parameters</service>
            <service>absmc_controller/set_parameters_atomically</service>
            <service>absmc_controller/get_parameters</service>
            <service>absmc_controller/describe_parameters</service>
            <service>absmc_controller/list_parameters</service>
            <service>absmc_controller/reset_estimates</service>
            <service>absmc_controller/reset_fault</service>
            <service>rig_driver/change_state</service>
            <service>rig_driver/get_state</service>
            <service>rig_driver/reset_fault</service>
          </services>
          <actions call="ALLOW">
            <action>rig_driver/calibrate</action>
          </actions>
        </profile>
      </profiles>
    </enclave>
  </enclaves>
</policy>
