"""Periodic motions: Fourier series, harmonic balance (AFT), continuation and frequency-response analysis."""
