# Parameters of the `trajectory` node (cyl_sim/trajectory_node.py), generate_parameter_library's format.
trajectory:
  window:
    type: int
    default_value: 1000
    description: "points per /desired message (one per control tick)"
    read_only: true
    validation:
      bounds<>: [1, 100000]
