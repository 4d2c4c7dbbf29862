"""gear_casadi: non-linear dynamics of gear trains on CasADi.

One entry per task, and the result types, are here; each subpackage exports its own public
names (``gear_casadi.ni``, ``gear_casadi.stability``, ``gear_casadi.periodic``, ...).

* Models: :func:`load_model` (a model file), :class:`GearTrain` (a train declared in Python),
  :func:`shipped_models`; both give a :class:`GearTrainModel` whose ``system()`` is the
  :class:`MechanicalSystem` every solver takes.
* Integration: :func:`simulate`, :func:`sweep` (bifurcation sweeps),
  :func:`coexisting_motions`, :func:`largest_lyapunov_exponent`.
* Harmonic balance: :func:`solve_orbit`, :func:`frequency_response` (with its options
  :class:`HarmonicBalanceOptions`, :class:`ContinuationOptions`, :class:`StabilityOptions`,
  :class:`CertifyOptions`), :func:`continue_branch`, :func:`certify_special_points`.
* Quasi-periodic motions: :func:`solve_torus`, :func:`torus_branch` (a train with incommensurate
  meshes), :func:`tori_from_neimark_sacker` (the tori born at a Neimark-Sacker point), with
  :class:`HarmonicSet`, :class:`TorusContinuationOptions`, :class:`TorusStabilityOptions`.
* Stability: :func:`floquet_multipliers`, :func:`shoot`.
* Studies and charts: :func:`run_study`, :func:`stability_chart`; C code: :func:`generate_code`.
* Results on disk: :func:`save_branches`, :func:`load_branches`, :func:`load_branch`,
  :func:`load_torus_branch`.

The names are imported on first use, so ``import gear_casadi`` is quick and loads CasADi only
when a name that needs it is asked for.  Importing changes no environment variable: the solvers'
dense algebra is on small matrices, where OpenBLAS threads only contend (a 195 x 195 solve took
0.3 ms single-threaded and 5-57 ms threaded on a busy 2-core machine), so a script that wants
the speed sets ``OPENBLAS_NUM_THREADS=1`` before numpy is imported, as the ``gear-casadi``
command does (docs: README.md#performance).
"""

from __future__ import annotations

import importlib

from ._version import __version__

#: public name -> the module that defines it
_EXPORTS = {
    # errors
    "GearCasadiError": "errors", "ModelFileError": "errors", "ParameterError": "errors",
    "ConvergenceError": "errors",
    # models
    "load_model": "model.modelfile", "parse_model": "model.modelfile", "GearTrainModel": "model.modelfile",
    "GearTrain": "model.declaration", "Shaft": "model.declaration", "Gear": "model.declaration",
    "Mesh": "model.declaration", "Coupling": "model.declaration", "Carrier": "model.declaration",
    "PlanetaryStage": "model.declaration", "Planets": "model.declaration", "StageGear": "model.declaration",
    "StageMesh": "model.declaration",
    "shipped_models": "model.catalogue", "shipped_model_path": "model.catalogue",
    "MechanicalSystem": "model.system",
    # integration
    "simulate": "ni.integration", "SimulationResult": "ni.integration",
    "sweep": "ni.sweep", "load_sweep": "ni.sweep", "SweepResult": "ni.sweep",
    "coexisting_motions": "ni.coexistence", "CoexistenceResult": "ni.coexistence",
    "largest_lyapunov_exponent": "ni.lyapunov", "LyapunovResult": "ni.lyapunov",
    # stability
    "floquet_multipliers": "stability.floquet", "FloquetResult": "stability.floquet",
    "shoot": "stability.shooting", "ShootingResult": "stability.shooting",
    # harmonic balance and continuation
    "solve_orbit": "periodic.orbit", "PeriodicOrbit": "periodic.orbit",
    "ContinuationOptions": "periodic.continuation", "continue_branch": "periodic.continuation",
    "frequency_response": "periodic.analysis", "FrequencyResponse": "periodic.analysis",
    "branch_from_orbit": "periodic.analysis", "switch_at_period_doubling": "periodic.analysis",
    "CertifyOptions": "periodic.certify", "certify_special_points": "periodic.certify",
    "HarmonicBalanceOptions": "periodic.options", "StabilityOptions": "periodic.options",
    "Branch": "periodic.branch", "BranchEnd": "periodic.branch", "SpecialPoint": "periodic.branch",
    # quasi-periodic motions (tori)
    "solve_torus": "periodic.quasi.analysis", "torus_branch": "periodic.quasi.analysis",
    "tori_from_neimark_sacker": "periodic.quasi.analysis", "TorusStabilityOptions": "periodic.quasi.analysis",
    "TorusContinuationOptions": "periodic.quasi.continuation", "HarmonicSet": "periodic.quasi.harmonics",
    "Torus": "periodic.quasi.balance", "TorusBranch": "periodic.quasi.branch",
    # results on disk
    "save_branches": "results.store", "load_branch": "results.store", "load_branches": "results.store",
    "load_torus_branch": "results.torus_store",
    # studies, charts, code
    "run_study": "studies.study", "load_study": "studies.study", "StudyResult": "studies.study",
    "stability_chart": "charts.chart", "load_chart": "charts.store", "SpecialPointCurve": "periodic.codim2.curve",
    "generate_code": "codegen.generate", "CodegenResult": "codegen.generate",
}

#: names that were exported here before and now live only in their subpackage
_MOVED = {
    "hb_functions": ("periodic.harmonic_balance", "gear_casadi.periodic.hb_functions"),
    "build_system": ("model.system", "gear_casadi.model.system.build_system"),
    "two_mesh_system": ("model.system", "gear_casadi.model.system.two_mesh_system"),
}

__all__ = sorted(_EXPORTS) + ["__version__"]


def __getattr__(name: str):
    if name in _EXPORTS:
        value = getattr(importlib.import_module(f".{_EXPORTS[name]}", __name__), name)
    elif name in _MOVED:
        from .deprecation import warn_renamed

        module, new = _MOVED[name]
        warn_renamed("gear_casadi", f"gear_casadi.{name}", new)
        return getattr(importlib.import_module(f".{module}", __name__), name)
    else:
        raise AttributeError(f"module 'gear_casadi' has no attribute {name!r}")
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
