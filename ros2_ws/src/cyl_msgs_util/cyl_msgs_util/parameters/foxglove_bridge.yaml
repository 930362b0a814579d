# Parameters of the `foxglove_bridge` node (cyl_msgs_util/foxglove_bridge.py), generate_parameter_library's format.
foxglove_bridge:
  port:
    type: int
    default_value: 8765
    description: "TCP port of the Foxglove WebSocket server (0: any free port, logged)"
    read_only: true
    validation:
      bounds<>: [0, 65535]
  address:
    type: string
    default_value: "127.0.0.1"
    description: "address to listen on (127.0.0.1: this machine only; 0.0.0.0: every interface)"
    read_only: true
  topics:
    type: string_array
    description: "topics to serve (unset or empty: every topic of a type in the Jazzy type store)"
    read_only: true
  send_buffer:
    type: int
    default_value: 1024
    description: "messages queued per client; a slow client loses the oldest, the graph never waits"
    read_only: true
    validation:
      bounds<>: [1, 1000000]
