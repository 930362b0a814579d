# Scenario `paper`: the simulation section of the paper, with mass parameter variation and disturbances.
# A user scenario file may give only some keys: it is merged over this file (a `trajectory` of another type
# replaces the paper's whole).
name: paper
duration: 10.0            # run length [s]
control_period: 0.001     # controller and zero-order-hold period [s]; a whole number of nanoseconds
substeps: 1               # RK4 sub-steps per control period
initial:
  q: [0.1, 0.3, 0.2]      # [rad, m, m]
  dq: [0.0, 0.0, 0.0]     # [rad/s, m/s, m/s]
nominal:                  # the model the controllers know (M0, C0, N0 = G0)
  J13: 1.0                # [kg m^2]
  m2: 1.0                 # [kg]
  m3: 1.0                 # [kg]
  g: 9.81                 # [m/s^2]
true_mass_scale: 1.2      # the plant's J13, m2, m3 = true_mass_scale x nominal
disturbances:             # Eq. 34-36
  viscous: {enabled: true, coefficients: [0.9, 0.9, 0.9]}   # F_d diagonal
  static: {enabled: true, coefficients: [0.9, 0.9, 0.9]}    # F_s, applied as F_s sign(dq)
  external: {enabled: true, amplitude: [10.0, 10.0, 10.0]}  # T_d = [a1 sin t, a2, a3]
trajectory:               # q_d = [0.5 sin t, 0.4 + 0.1 sin t, 0.3 + 0.1 sin t]
  type: sinusoid
  offset: [0.0, 0.4, 0.3]
  amplitude: [0.5, 0.1, 0.1]
  frequency: 1.0          # [rad/s]
design_uncertainty:       # the bounds of Eq. 7 the robust controller is designed for (see cyl_control.robust)
  mass_scale: 0.2         # |true/nominal - 1| for J13, m2, m3
  viscous: 0.9            # bound on each F_d entry
  static: 0.9             # bound on each F_s entry
  external: [10.0, 10.0, 10.0]   # bound on |T_d| per joint
  radial_max: 0.6         # largest radial extension q2 in the workspace [m]
  speed_max: 1.0          # bound on every joint speed [rad/s or m/s]
# Non-idealities, all off in the paper (cyl_sim.sensing, cyl_sim.actuation): what the controller measures and
# what the joints receive. The plant, /joint_states and the metrics keep the true state.
sensor:
  noise: {enabled: false, seed: 0, position_std: [1.0e-4, 1.0e-4, 1.0e-4], velocity_std: [1.0e-3, 1.0e-3, 1.0e-3]}
  quantization: {enabled: false, position: [1.5339808e-3, 1.0e-5, 1.0e-5], velocity: [0.0, 0.0, 0.0]}  # 12-bit q1
actuator:
  saturation: {enabled: false, limit: [100.0, 100.0, 100.0]}   # |tau_i| <= limit_i, applied by the plant
  delay_periods: 0        # the plant applies the command of delay_periods control periods before
