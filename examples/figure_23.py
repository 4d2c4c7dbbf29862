"""Fig. 23: 2T and 3T motions for zeta = 0.075, 0.05, 0.03, 0.02 with b1 = b2 = 1/3.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 23 (Sec. 4.3), recomputed.
zeta scales c1 and c2 of Table 1 by zeta / 0.05; harmonic balance from the 1T branch and its
period-doublings, islands (the 2T island of zeta = 0.075, the 3T "boomerangs") from orbits found
by numerical integration, CVODES checks where the stable 2T motion of zeta = 0.05 ends.
Writes figure_23.png, figure_23.json and the study (figure_23_data/).  See
gear_casadi/paper/study_figures.py for how, docs/parameter_studies.md for the numbers.

Run:  python examples/figure_23.py [--fast] [--out DIR] [--model FILE] [--executor process|serial|dask] [--workers K]
      (the same as: gear-casadi figure 23 [--fast] [--out DIR], which uses 2 worker processes)
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(23))
