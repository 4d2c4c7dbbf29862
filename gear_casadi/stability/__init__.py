"""Stability of periodic motions: Floquet multipliers and shooting on the exact flow map."""
