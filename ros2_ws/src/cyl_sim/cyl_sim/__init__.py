"""
Cylindrical manipulator simulation: ROS-free core and node shells.

The core is the model, integrator, trajectories and scenarios.
"""

import os


# The workbench's linear algebra is 3x3 and 6x6 per control tick: BLAS worker threads only add
# hand-off cost (measured: the adaptive optimal controller runs 4x slower with OpenBLAS's default
# threads on 2 cores). This takes effect when cyl_sim is imported before numpy, as every entry
# point here does; a value set outside wins.
for _variable in ('OPENBLAS_NUM_THREADS', 'OMP_NUM_THREADS', 'MKL_NUM_THREADS'):
    os.environ.setdefault(_variable, '1')
