# The paper scenario as ROS parameters, for every node (`/**`): ros2 run cyl_sim plant --ros-args
# --params-file $(ros2 pkg prefix cyl_sim)/share/cyl_sim/config/paper.yaml. Descriptions: ros2 param describe.
/**:
  ros__parameters:
    scenario: paper
    duration: 10.0
    control_period: 0.001
    substeps: 1
    initial.q: [0.1, 0.3, 0.2]
    initial.dq: [0.0, 0.0, 0.0]
    nominal.J13: 1.0
    nominal.m2: 1.0
    nominal.m3: 1.0
    nominal.g: 9.81
    true_mass_scale: 1.2
    disturbances.viscous.enabled: true
    disturbances.viscous.coefficients: [0.9, 0.9, 0.9]
    disturbances.static.enabled: true
    disturbances.static.coefficients: [0.9, 0.9, 0.9]
    disturbances.external.enabled: true
    disturbances.external.amplitude: [10.0, 10.0, 10.0]
    trajectory.type: sinusoid
    trajectory.offset: [0.0, 0.4, 0.3]
    trajectory.amplitude: [0.5, 0.1, 0.1]
    trajectory.frequency: 1.0
    design_uncertainty.mass_scale: 0.2
    design_uncertainty.viscous: 0.9
    design_uncertainty.static: 0.9
    design_uncertainty.external: [10.0, 10.0, 10.0]
    design_uncertainty.radial_max: 0.6
    design_uncertainty.speed_max: 1.0
