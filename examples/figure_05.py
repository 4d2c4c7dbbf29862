"""Fig. 5: Fig. 3 enlarged to 0.8 <= Lambda <= 2.4.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 5, recomputed on the baseline model
(models/al_shyyab_2005.toml).  See gear_casadi/paper/computations.py for how, docs/validation.md for the numbers.

Run:  python examples/figure_05.py [--fast] [--out DIR] [--model FILE]
      (the same as: gear-casadi figure 5 [--fast] [--out DIR])
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(5))
