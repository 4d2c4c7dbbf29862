"""Fig. 12: bifurcation diagram on the upper 2T branch, 2.05 -> 1.1 (the paper: 2.1 -> 1.1).

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 12, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_12.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 12 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(12))
