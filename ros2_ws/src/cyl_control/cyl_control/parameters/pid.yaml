# Constants of the PID controller (cyl_control/controllers/pid.py), generate_parameter_library's format.
pid:
  kp:
    type: double
    default_value: 20.0
    description: "proportional gain [N/m or N m/rad]"
    validation:
      gt_eq<>: [0.0]
  ki:
    type: double
    default_value: 2.0
    description: "integral gain [N/(m s) or N m/(rad s)]"
    validation:
      gt_eq<>: [0.0]
  kd:
    type: double
    default_value: 30.0
    description: "derivative gain [N s/m or N m s/rad]"
    validation:
      gt_eq<>: [0.0]
