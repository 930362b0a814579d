# The scenario's parameters, generate_parameter_library's format: every node declares them (read-only), so one
# parameter file configures all nodes alike. `scenario` names the base (paper, nominal or a YAML file merged
# over paper); every other key is a key of the scenario files (nested maps there, dotted names here), whose
# values the base gives: scenarios/paper.yaml holds the paper's. The trajectory keys a scenario has depend on
# trajectory.type (cyl_sim.scenario.TRAJECTORY_KEYS).
scenario:
  scenario:
    type: string
    default_value: paper
    description: "scenario: paper, nominal or a YAML file merged over paper"
    read_only: true
  name:
    type: string
    description: "scenario name, in logs and metrics (a file's default: its stem)"
    read_only: true
  duration:
    type: double
    description: "run length [s]"
    read_only: true
    validation:
      gt<>: [0.0]
  control_period:
    type: double
    description: "control and zero-order-hold period [s], a whole number of nanoseconds"
    read_only: true
    validation:
      gt<>: [0.0]
  substeps:
    type: int
    description: "RK4 sub-steps per control period"
    read_only: true
    validation:
      bounds<>: [1, 1000]
  initial:
    q:
      type: double_array
      description: "initial joint positions [rad, m, m]"
      read_only: true
      validation:
        fixed_size<>: [3]
    dq:
      type: double_array
      description: "initial joint velocities [rad/s, m/s, m/s]"
      read_only: true
      validation:
        fixed_size<>: [3]
  nominal:
    J13:
      type: double
      description: "nominal base inertia J13 [kg m^2] (known to the controllers)"
      read_only: true
    m2:
      type: double
      description: "nominal radial link mass m2 [kg]"
      read_only: true
    m3:
      type: double
      description: "nominal vertical link mass m3 [kg]"
      read_only: true
    g:
      type: double
      description: "gravitational acceleration [m/s^2]"
      read_only: true
  true_mass_scale:
    type: double
    description: "the plant's J13, m2, m3 = true_mass_scale x nominal (mass parameter variation)"
    read_only: true
    validation:
      gt<>: [0.0]
  disturbances:
    viscous:
      enabled:
        type: bool
        description: "viscous friction F_d dq on (Eq. 34)"
        read_only: true
      coefficients:
        type: double_array
        description: "F_d diagonal [N s/m, N m s/rad]"
        read_only: true
        validation:
          fixed_size<>: [3]
    static:
      enabled:
        type: bool
        description: "static friction F_s sign(dq) on (Eq. 35)"
        read_only: true
      coefficients:
        type: double_array
        description: "F_s per joint [N m, N]"
        read_only: true
        validation:
          fixed_size<>: [3]
    external:
      enabled:
        type: bool
        description: "external disturbance T_d on (Eq. 36)"
        read_only: true
      amplitude:
        type: double_array
        description: "T_d = [a1 sin t, a2, a3] amplitudes [N m, N]"
        read_only: true
        validation:
          fixed_size<>: [3]
  trajectory:
    type:
      type: string
      description: "reference kind"
      read_only: true
      validation:
        one_of<>: [["sinusoid", "sum_of_sines", "quintic"]]
    offset:
      type: double_array
      description: "sinusoid, sum_of_sines: reference offset [rad, m, m]"
      read_only: true
      validation:
        fixed_size<>: [3]
    amplitude:
      type: double_array
      description: "sinusoid: amplitude per joint [rad, m, m]"
      read_only: true
      validation:
        fixed_size<>: [3]
    frequency:
      type: double
      description: "sinusoid: angular frequency [rad/s]"
      read_only: true
    phase:
      type: double
      description: "sinusoid: phase [rad] (unset: 0)"
      read_only: true
    terms:
      type: double_array
      description: >-
        sum_of_sines: the terms; in a scenario file a list of {amplitude: [3 numbers], frequency, phase}, as a
        parameter 5 numbers per term: amplitude [rad, m, m], frequency [rad/s], phase [rad]
      read_only: true
    start:
      type: double_array
      description: "quintic: start position [rad, m, m]"
      read_only: true
      validation:
        fixed_size<>: [3]
    goal:
      type: double_array
      description: "quintic: goal position [rad, m, m]"
      read_only: true
      validation:
        fixed_size<>: [3]
    duration:
      type: double
      description: "quintic: move duration [s]"
      read_only: true
    start_time:
      type: double
      description: "quintic: start time [s] (unset: 0)"
      read_only: true
  design_uncertainty:
    mass_scale:
      type: double
      description: "robust design: relative mass error bound s (below 1)"
      read_only: true
      validation:
        gt_eq<>: [0.0]
    viscous:
      type: double
      description: "robust design: bound on each F_d entry [N s/m, N m s/rad]"
      read_only: true
      validation:
        gt_eq<>: [0.0]
    static:
      type: double
      description: "robust design: bound on each F_s entry [N m, N]"
      read_only: true
      validation:
        gt_eq<>: [0.0]
    external:
      type: double_array
      description: "robust design: bound on |T_d| per joint [N m, N]"
      read_only: true
      validation:
        fixed_size<>: [3]
        gt_eq<>: [0.0]
    radial_max:
      type: double
      description: "robust design: largest radial extension q2 [m]"
      read_only: true
      validation:
        gt_eq<>: [0.0]
    speed_max:
      type: double
      description: "robust design: bound on every joint speed [rad/s, m/s]"
      read_only: true
      validation:
        gt_eq<>: [0.0]
  sensor:
    noise:
      enabled:
        type: bool
        description: "Gaussian measurement noise on the q and dq the controller receives"
        read_only: true
      seed:
        type: int
        description: "seed of the noise (numpy default_rng): the same seed, the same noise"
        read_only: true
        validation:
          gt_eq<>: [0]
      position_std:
        type: double_array
        description: "noise standard deviation of q per joint [rad, m, m]"
        read_only: true
        validation:
          fixed_size<>: [3]
          gt_eq<>: [0.0]
      velocity_std:
        type: double_array
        description: "noise standard deviation of dq per joint [rad/s, m/s, m/s]"
        read_only: true
        validation:
          fixed_size<>: [3]
          gt_eq<>: [0.0]
    quantization:
      enabled:
        type: bool
        description: "quantised measurement: q and dq rounded to their resolutions (after the noise)"
        read_only: true
      position:
        type: double_array
        description: "resolution of q per joint (an encoder step; 0: not quantised) [rad, m, m]"
        read_only: true
        validation:
          fixed_size<>: [3]
          gt_eq<>: [0.0]
      velocity:
        type: double_array
        description: "resolution of dq per joint (0: not quantised) [rad/s, m/s, m/s]"
        read_only: true
        validation:
          fixed_size<>: [3]
          gt_eq<>: [0.0]
  actuator:
    saturation:
      enabled:
        type: bool
        description: "torque saturation applied by the plant (the applied-torque metrics report it)"
        read_only: true
      limit:
        type: double_array
        description: "actuator limit |tau_i| <= limit_i per joint [N m, N, N]"
        read_only: true
        validation:
          fixed_size<>: [3]
          gt<>: [0.0]
    delay_periods:
      type: int
      description: "command delay: the plant applies the command of that many control periods before"
      read_only: true
      validation:
        bounds<>: [0, 1000]
