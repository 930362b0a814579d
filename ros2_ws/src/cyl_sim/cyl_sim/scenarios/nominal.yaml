# Scenario `nominal`: the paper's run without uncertainty (Figs. 5-6): the plant equals the nominal model and
# friction and T_d are off. The robust controller keeps the design bounds of `paper`.
name: nominal
true_mass_scale: 1.0
disturbances:
  viscous: {enabled: false}
  static: {enabled: false}
  external: {enabled: false}
