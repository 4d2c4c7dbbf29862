"""Fig. 4: mean components of p1 and p2 on the same branches, with NI points.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 4, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_04.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 4 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(4))
