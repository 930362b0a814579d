# Parameters of the `player` node (cyl_msgs_util/player_node.py), generate_parameter_library's format.
player:
  bag:
    type: string
    default_value: ""
    description: "bag directory or .mcap file to replay"
    read_only: true
  rate:
    type: double
    default_value: 1.0
    description: "replay speed: bag seconds per wall second"
    read_only: true
    validation:
      bounds<>: [1.0e-3, 1.0e+3]
  topics:
    type: string_array
    description: "topics to replay (unset or empty: all)"
    read_only: true
  loop:
    type: bool
    default_value: false
    description: "start again after the last message"
    read_only: true
  start_delay:
    type: double
    default_value: 0.5
    description: "wall time from creating the publishers to the first message [s]"
    read_only: true
    validation:
      bounds<>: [0.0, 60.0]
