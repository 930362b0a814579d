# A scenario file for `--scenario`: merged over the `paper` scenario (only the keys it gives change).
# A payload half again as heavy as the nominal model, on a faster reference; the robust
# controller is designed for that uncertainty.
name: heavy_payload
duration: 5.0             # run length [s]
true_mass_scale: 1.5      # the plant's J13, m2, m3 = 1.5 x nominal
trajectory:
  type: sinusoid
  offset: [0.0, 0.4, 0.3]
  amplitude: [0.5, 0.1, 0.1]
  frequency: 2.0          # [rad/s]
design_uncertainty:
  mass_scale: 0.5         # |true/nominal - 1| the robust controller is designed for
  speed_max: 1.5          # bound on every joint speed [rad/s or m/s]
