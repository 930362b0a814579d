# cyl study examples/studies/mass_beyond_design.yaml --out out/study
# Every registered controller (robust in each mode, PID, FOPID, adaptive optimal, ...) against a true
# mass scale drawn from 0.6-1.8, beyond the robust design's bound of 0.8-1.2
# (design_uncertainty.mass_scale 0.2 of paper.yaml), over the paper's disturbances.
name: mass_beyond_design
scenario: paper
samples: 100
seed: 1
set:
  duration: 2.0
distributions:
  true_mass_scale: {uniform: [0.6, 1.8]}
controllers: all
error_threshold: 0.035    # rms ||e|| [rad, m] of the robustness margin
