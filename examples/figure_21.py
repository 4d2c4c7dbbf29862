"""Fig. 21: the motion at Lambda = 1.72 reached by the Fig. 17 sweep (paper: chaotic); (a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincaré map.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 21, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_21.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 21 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(21))
