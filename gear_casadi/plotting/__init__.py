"""Figures: each function takes an optional matplotlib ``ax`` (or ``fig``) and returns it.

Library code never calls ``plt.show()`` and never changes global rcParams.
"""
