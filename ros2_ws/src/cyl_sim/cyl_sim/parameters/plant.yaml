# Parameters of the `plant` node (cyl_sim/plant_node.py), generate_parameter_library's format. The safety
# limits' defaults are also those of cyl_sim.safety.SafetyLimits (the offline engine's).
plant:
  mode:
    type: string
    default_value: lockstep
    description: "stepping: lockstep (wait for each command) or free_running"
    read_only: true
    validation:
      one_of<>: [["lockstep", "free_running"]]
  real_time_factor:
    type: double
    default_value: 1.0
    description: "free running: simulated seconds per wall second"
    read_only: true
    validation:
      bounds<>: [1.0e-3, 1.0e+3]
  resend_period:
    type: double
    default_value: 0.2
    description: "lockstep: wall time before an unanswered state is published again [s]"
    read_only: true
    validation:
      bounds<>: [1.0e-3, 60.0]
  lockstep_timeout:
    type: double
    default_value: 10.0
    description: "lockstep: wall time without an answer before the run stops with an error [s]"
    read_only: true
    validation:
      gt_eq<>: [1.0e-3]
  command_timeout:
    type: double
    default_value: 0.1
    description: >-
      free running: simulation time without a valid command before the watchdog applies safe_action [s]
      (the last command is held until then)
    validation:
      gt_eq<>: [0.0]
  safe_action:
    type: string
    default_value: hold
    description: >-
      watchdog action: hold the position the watchdog took over at (nominal gravity compensation plus a
      critically damped 20 rad/s PD on the nominal inertia), zero torque, or nominal gravity compensation
      alone
    validation:
      one_of<>: [["hold", "zero", "gravity"]]
  autostart:
    type: bool
    default_value: true
    description: >-
      start by itself once wait_for_subscribers listen on /joint_states; false waits for start() (a runner
      that first waits for discovery)
    read_only: true
  wait_for_subscribers:
    type: int
    default_value: 1
    description: "autostart: /joint_states subscribers to wait for before the first state"
    read_only: true
    validation:
      bounds<>: [0, 1000]
  torque_limit:
    type: double_array
    default_value: [500.0, 500.0, 500.0]
    description: "per-joint torque limit |tau_i| [N m, N, N]; commands are clamped"
    read_only: true
    validation:
      fixed_size<>: [3]
      gt<>: [0.0]
  radial_range:
    type: double_array
    default_value: [-1.0, 2.0]
    description: "allowed radial extension [r_min, r_max] of q2 [m]"
    read_only: true
    validation:
      fixed_size<>: [2]
  vertical_range:
    type: double_array
    default_value: [-1.0, 2.0]
    description: "allowed vertical stroke [z_min, z_max] of q3 [m]"
    read_only: true
    validation:
      fixed_size<>: [2]
