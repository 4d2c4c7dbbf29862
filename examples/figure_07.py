"""Fig. 7: A_{1/3}, A_{1/2} and A_1 of p2.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 7, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_07.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 7 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(7))
