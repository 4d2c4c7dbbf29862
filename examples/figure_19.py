"""Fig. 19: the motion at Lambda = 1.87 reached by the Fig. 17 sweep (paper: 6T); (a) p1 against t/T, (b) spectrum, (c) phase plane, (d) Poincaré map.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 19, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_19.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 19 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(19))
