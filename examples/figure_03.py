"""Fig. 3: r.m.s. (Eq. 14a) of p1 and p2 on the 1T, 2T and 3T HB branches, with NI points.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 3, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_03.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 3 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(3))
