"""Fig. 17: bifurcation diagram of the 3T branch from 2.2605 down to 1.1.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 17, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_17.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 17 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(17))
