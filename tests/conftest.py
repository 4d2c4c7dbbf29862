"""Test-session settings that must precede every import of numpy."""

import os

# The solvers' dense algebra is on small matrices, where OpenBLAS threads only contend (see
# gear_casadi/__init__.py); a test module that imports numpy before gear_casadi would miss that.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
