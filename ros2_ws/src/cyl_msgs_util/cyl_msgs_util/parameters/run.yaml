# The parameter every node of a run declares (plant, trajectory, controller nodes, recorder), in
# generate_parameter_library's format.
run:
  run_id:
    type: string
    default_value: ""
    description: >-
      the run this node belongs to, stamped as header.frame_id on every state, command, desired and
      diagnostic it publishes; messages of another run are refused and counted. Give each run sharing a
      domain its own (cyl run and cyl paper make one per run)
    read_only: true
