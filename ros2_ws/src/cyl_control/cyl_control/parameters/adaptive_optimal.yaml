# Constants of the adaptive optimal controller (cyl_control/controllers/adaptive_optimal.py),
# generate_parameter_library's format.
adaptive_optimal:
  q_position:
    type: double
    default_value: 1.0e+4
    description: "LQR state weight on position error"
    validation:
      gt_eq<>: [1.0e-9]
  q_velocity:
    type: double
    default_value: 1.0
    description: "LQR state weight on velocity error"
    validation:
      gt_eq<>: [0.0]
  r:
    type: double
    default_value: 0.1
    description: "LQR input weight"
    validation:
      gt_eq<>: [1.0e-9]
  riccati_period:
    type: double
    default_value: 0.01
    description: "time between Riccati re-solves [s]"
    validation:
      gt_eq<>: [0.0]
  adaptation_gain:
    type: double
    default_value: 2.0
    description: "Gamma = adaptation_gain I of the parameter update"
    validation:
      gt_eq<>: [0.0]
  theta_min_ratio:
    type: double
    default_value: 0.2
    description: "lower projection bound on the estimates, x nominal"
    validation:
      gt_eq<>: [0.0]
  theta_max_ratio:
    type: double
    default_value: 5.0
    description: "upper projection bound on the estimates, x nominal"
    validation:
      gt_eq<>: [1.0]
  sigma:
    type: double
    default_value: 1.0
    description: >-
      sigma-modification: leakage of the estimates toward the nominal theta0, d(theta)/dt = -Gamma (Y's +
      sigma (theta - theta0)) [1/s]; 0 is the pure gradient law, whose estimates drift under friction and
      T_d (J13 to the projection floor in the paper's scenario)
    validation:
      gt_eq<>: [0.0]
