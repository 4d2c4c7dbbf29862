"""Numerical integration: CVODES and fixed-step integrators, period detection, Lyapunov exponents,
coexisting motions and brute-force bifurcation sweeps."""
