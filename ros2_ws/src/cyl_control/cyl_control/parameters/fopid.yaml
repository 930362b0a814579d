# Constants of the FOPID controller (cyl_control/controllers/fopid.py), generate_parameter_library's format.
fopid:
  kp:
    type: double
    default_value: 30.0
    description: "proportional gain"
    validation:
      gt_eq<>: [0.0]
  ki:
    type: double
    default_value: 2.0
    description: "fractional integral gain"
    validation:
      gt_eq<>: [0.0]
  kd:
    type: double
    default_value: 30.0
    description: "fractional derivative gain"
    validation:
      gt_eq<>: [0.0]
  lambda_order:
    type: double
    default_value: 0.5
    description: "integral order lambda"
    validation:
      bounds<>: [0.0, 2.0]
  mu_order:
    type: double
    default_value: 0.35
    description: "derivative order mu"
    validation:
      bounds<>: [0.0, 2.0]
  memory:
    type: double
    default_value: 0.0
    description: "GL memory length [s]; 0 keeps the whole run"
    validation:
      gt_eq<>: [0.0]
  gl_form:
    type: string
    default_value: fast
    description: "GL sum: fast (fitted exponentials, O(1) per tick, about 1e-12 off) or exact (O(memory))"
    validation:
      one_of<>: [["fast", "exact"]]
  derivative_form:
    type: string
    default_value: riemann_liouville
    description: "D^mu of e (riemann_liouville: GL as is, kick from e(0)) or of e - e(0) (caputo)"
    validation:
      one_of<>: [["riemann_liouville", "caputo"]]
