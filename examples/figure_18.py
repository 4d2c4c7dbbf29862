"""Fig. 18: the motion at Lambda = 2.2605 reached by the Fig. 17 sweep (paper: 3T); (a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincaré map.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 18, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_18.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 18 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(18))
