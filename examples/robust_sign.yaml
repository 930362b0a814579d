# A parameters file for the node executables (`--ros-args --params-file examples/robust_sign.yaml`):
# every node (/**) runs 5 s of the paper scenario; the controller nodes take the robust law in
# sign mode with k = 1 (nodes that do not declare a parameter ignore it).
/**:
  ros__parameters:
    duration: 5.0
    robust.mode: sign
    robust.k: 1.0
