"""Fig. 8: bifurcation diagram sweeping Lambda down from 4.0 to 2.0.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 8, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_08.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 8 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(8))
