"""Fig. 10: the motion at Lambda = 2.475 reached by the Fig. 8 sweep (paper: 4T); (a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincaré map.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 10, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_10.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 10 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(10))
