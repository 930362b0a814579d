# Constants of the computed-torque controller (cyl_control/controllers/computed_torque.py), generate_parameter_library's
# format. kp and kd have no default: unset, they are the robust law's effective PD at c and k.
computed_torque:
  kp:
    type: double
    description: "position gain on the acceleration, a = ddq_d + kd de + kp e + ki int(e) [1/s^2] (unset: c kd)"
    validation:
      gt_eq<>: [0.0]
  kd:
    type: double
    description: "velocity gain [1/s] (unset: k times the mean ||u_eq|| of Eq. 29 along the desired trajectory)"
    validation:
      gt_eq<>: [0.0]
  ki:
    type: double
    default_value: 0.0
    description: "integral gain [1/s^3]"
    validation:
      gt_eq<>: [0.0]
  c:
    type: double
    default_value: 15.0
    description: "slope c of the robust law whose effective PD the unset gains match [1/s] (Eq. 16)"
    validation:
      gt_eq<>: [0.0]
  k:
    type: double
    default_value: 1.0
    description: "robust gain k of the robust law whose effective PD the unset gains match (Eq. 27)"
    validation:
      gt_eq<>: [0.0]
