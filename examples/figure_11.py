"""Fig. 11: the motion at Lambda = 2.35 reached by the Fig. 8 sweep (paper: chaotic); (a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincaré map.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 11, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_11.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 11 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(11))
