# Parameters of the controller nodes (cyl_control/controller_node.py) besides each controller's constants
# (`<controller>.<name>`, from the controller's schema beside this file), generate_parameter_library's format.
controller_node:
  controller:
    type: string
    description: "the active controller; default: the executable's (controller_host: robust)"
    validation:
      one_of<>: [["robust", "pid", "fopid", "adaptive_optimal", "computed_torque"]]
  handover_time:
    type: double
    default_value: 0.1
    description: "bumpless hand-over: decay time of the torque offset after a switch [s]"
    validation:
      gt_eq<>: [0.0]
  desired_tolerance:
    type: double
    default_value: 0.01
    description: "oldest desired still used for a state without its own [s]"
    validation:
      bounds<>: [0.0, 10.0]
