"""shimmy: nonlinear dynamics of a towed caster wheel (wheel shimmy)."""

import os

# One BLAS thread per process unless the user set otherwise (before numpy loads OpenBLAS):
# every matrix here is small (4 × 4 exponentials, Jacobians of a few hundred rows), the cores
# go to worker processes, and a multithreaded OpenBLAS spends milliseconds waking its threads
# on each small call (a 4 × 4 expm: 15 µs on one thread, 4-7 ms on two while the other core
# is busy). Worker processes get one thread from joblib anyway.
for _var in ("OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_var, "1")

# loky's resource tracker (a process of its own, inheriting this environment) may warn that a
# resource it cleans up after a Ctrl-C is gone already (the parent removed it first): a stray
# line after "interrupted". Silenced in its interpreter, unless the user set warnings filters.
os.environ.setdefault("PYTHONWARNINGS", "ignore:resource_tracker:UserWarning")

__version__ = "0.17.0"
