"""Fig. 24: 2T motions for mesh-stiffness amplitudes kappa_2 = 0.42, 0.3 and 0.2.

Al-shyyab & Kahraman, J. Sound Vib. 279 (2005), Fig. 24 (Sec. 4.3), recomputed.
Baseline model with kappa_2^(1) = kappa_2^(2) = kappa: the 1T branch, the 2T branches born at its
period-doublings, and the closed 2T loop of kappa = 0.2 found by numerical integration at 3.6.
Writes figure_24.png, figure_24.json and the study (figure_24_data/).  See
gear_casadi/paper/study_figures.py for how, docs/parameter_studies.md for the numbers.

Run:  python examples/figure_24.py [--fast] [--out DIR] [--model FILE] [--executor process|serial|dask] [--workers K]
      (the same as: gear-casadi figure 24 [--fast] [--out DIR], which uses 2 worker processes)
"""

import sys

from gear_casadi.cli.figure import example_main

if __name__ == "__main__":
    sys.exit(example_main(24))
