# Controller constants of the paper (c = 15, k = 1; PID 20/2/30; FOPID 30/2/30, 0.5, 0.35) for every
# controller node. robust.rho, alpha, beta, d and phi are left out: by default they are derived from the
# scenario's design uncertainty (cyl_control/controllers/robust.py); set them here to fix them.
/**:
  ros__parameters:
    handover_time: 0.1
    robust.mode: linear
    robust.c: 15.0
    robust.k: 1.0
    robust.boundary_layer: 0.05
    pid.kp: 20.0
    pid.ki: 2.0
    pid.kd: 30.0
    fopid.kp: 30.0
    fopid.ki: 2.0
    fopid.kd: 30.0
    fopid.lambda_order: 0.5
    fopid.mu_order: 0.35
    fopid.memory: 0.0
    adaptive_optimal.q_position: 10000.0
    adaptive_optimal.q_velocity: 1.0
    adaptive_optimal.r: 0.1
    adaptive_optimal.riccati_period: 0.01
    adaptive_optimal.adaptation_gain: 2.0
    adaptive_optimal.theta_min_ratio: 0.2
    adaptive_optimal.theta_max_ratio: 5.0
