# Constants of the robust controller (cyl_control/controllers/robust.py), generate_parameter_library's format.
# rho, alpha, beta, d and phi have no default: unset, they are derived from the scenario's design uncertainty
# and c (robust.py's docstring).
robust:
  mode:
    type: string
    default_value: linear
    description: "switching: sign (Eq. 27), linear u_rs (Eq. 37), saturation (boundary layer)"
    validation:
      one_of<>: [["sign", "linear", "saturation"]]
  c:
    type: double
    default_value: 15.0
    description: "sliding surface slope c of S = de + c e [1/s] (Eq. 16)"
    validation:
      gt_eq<>: [0.0]
  k:
    type: double
    default_value: 1.0
    description: >-
      robust gain k (Eq. 27). Eq. 8 uses M0 for the unknown M, so dS/dt = -M^-1 M0 u + ..., and the
      argument of Eq. 26 needs k >= max eig(M0^-1 M) (the plant's mass ratio; 1 + s over the design bound
      s), not k >= 1: k >= 1.2 for the paper's 20% heavier plant
    validation:
      gt_eq<>: [0.0]
  boundary_layer:
    type: double
    default_value: 0.05
    description: "boundary layer width Phi of sat(S / Phi), saturation mode"
    validation:
      gt_eq<>: [1.0e-9]
  rho:
    type: double
    description: "mu1^-1 delta_m, weight of ||ddq_d|| in Eq. 29 (unset: derived)"
    validation:
      gt_eq<>: [0.0]
  alpha:
    type: double
    description: "weight of ||dq_d|| in Eq. 29 (unset: derived)"
    validation:
      gt_eq<>: [0.0]
  beta:
    type: double
    description: "weight of ||dq|| in Eq. 29 (unset: derived)"
    validation:
      gt_eq<>: [0.0]
  d:
    type: double
    description: "weight of ||de|| in Eq. 29 (unset: derived from c)"
    validation:
      gt_eq<>: [0.0]
  phi:
    type: double
    description: "constant term of Eq. 29 (unset: derived)"
    validation:
      gt_eq<>: [0.0]
