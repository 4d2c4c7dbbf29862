"""The shipped model files, installed with gear_casadi as package data (``gear-casadi models`` lists them)."""
