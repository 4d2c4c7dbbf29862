"""Fig. 22: 2T motions for input torques T1 = 50, 100 and 150 N m.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 22 (Sec. 4.3), recomputed.
Harmonic balance on the baseline model (Table 1 damping, b1 = b2 = 1): the 1T branch from
Lambda = 4.5 down to 1.0 and every 2T branch born at one of its period-doublings.
Writes figure_22.png, figure_22.json and the study (figure_22_data/).  See
gear_casadi/paper/study_figures.py for how, docs/parameter_studies.md for the numbers.

Run:  python examples/figure_22.py [--fast] [--out DIR] [--model FILE] [--executor process|serial|dask] [--workers K]
      (the same as: gear-casadi figure 22 [--fast] [--out DIR], which uses 2 worker processes)
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(22))
