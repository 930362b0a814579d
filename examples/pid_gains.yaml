# A parameters file for a controller node: PID gains above the defaults (20, 2, 30), for
# `ros2 run cyl_control controller_host --ros-args --params-file examples/pid_gains.yaml`
# and a run-time switch to `pid` (ros2 param set /controller_host controller pid).
/**:
  ros__parameters:
    pid.kp: 40.0
    pid.ki: 4.0
    pid.kd: 30.0
