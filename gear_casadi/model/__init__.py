"""The model layer: model files and their validation, the gear-train topology, the reductions to
dimensionless form and the equations of motion frozen into CasADi functions."""
