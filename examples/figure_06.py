"""Fig. 6: A_{1/3}, A_{1/2} and A_1 of p1.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 6, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_06.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 6 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(6))
