"""
Set-up tooling of the development venv (not a ROS package, not installed with the workbench).

``ament_shim`` makes the venv an ament prefix for the three packages; ``ros2_fallback`` is the
``ros2 run`` / ``ros2 pkg`` stand-in it installs when no real ``ros2`` is on ``PATH``.
"""
