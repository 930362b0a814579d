# Parameters of the `recorder` node (cyl_msgs_util/recorder_node.py), generate_parameter_library's format.
recorder:
  output:
    type: string
    description: "bag directory to create (must not exist, or be empty); default: bags/run_<YYYYmmdd_HHMMSS>"
    read_only: true
  topics:
    type: string_array
    description: "topics to record; default: the workbench's /joint_states, /desired, /joint_commands, /clock"
    read_only: true
  compression:
    type: string
    default_value: zstd
    description: "MCAP chunk compression"
    read_only: true
    validation:
      one_of<>: [["zstd", "lz4", "none"]]
  chunk_size:
    type: int
    description: >-
      uncompressed MCAP chunk size [bytes]; a chunk is written when full or flush_period old;
      default: 1048576 (bag_writer's)
    read_only: true
    validation:
      gt_eq<>: [1]
  flush_period:
    type: double
    description: >-
      wall time after which the open chunk is written to the file [s]: a killed recorder loses the
      open chunk, at most about this much; default: 0.5 (bag_writer's)
    read_only: true
    validation:
      bounds<>: [0.001, 60.0]
  custom_data:
    type: string_array
    default_value: [""]
    description: "KEY=VALUE pairs stored in the bag metadata (custom_data)"
    read_only: true
  match_timeout:
    type: double
    default_value: 0.0
    description: >-
      wait up to this long [s] for a publisher of each other run topic recorded (/joint_commands,
      /desired) to match before subscribing to /joint_states, so that a plant waiting for the
      recorder starts only once the recorder can take every command and window; 0: subscribe at once
    read_only: true
    validation:
      gt_eq<>: [0.0]
