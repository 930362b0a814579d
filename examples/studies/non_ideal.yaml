# cyl study examples/studies/non_ideal.yaml --out out/non_ideal
# Mass, friction, disturbance and reference uncertain together: each sample its own scenario, the
# batchable controllers integrated together by the batch engine all the same.
name: non_ideal
scenario: paper
samples: 60
seed: 2
set:
  duration: 2.0
distributions:
  true_mass_scale: {uniform: [0.6, 1.8]}
  disturbances.viscous.coefficients[0]: {uniform: [0.0, 2.0]}
  disturbances.static.coefficients[1]: {uniform: [0.0, 2.0]}
  disturbances.external.amplitude[0]: {normal: [10.0, 3.0]}
  disturbances.external.amplitude[2]: {choice: [0.0, 10.0, 20.0]}
  trajectory.frequency: {uniform: [0.5, 2.0]}
controllers: [robust:sign, robust:linear, robust:saturation, pid, fopid, adaptive_optimal]
error_threshold: 0.05
