"""The limits gear_casadi states up front, and the checks that enforce them.

Each limit is here because past it a run is meaningless, or would exhaust the machine before
saying so: memory is estimated before anything is allocated.  Every check raises
ParameterError naming the argument, the limit and why (docs/reliability.md lists them).

It is also the one home of the generic argument checks every layer shares: a positive number
(:func:`check_positive`), an integer with a minimum (:func:`check_int`), a state of a system
(:func:`check_state`) and a parameter vector of its layout (:func:`check_theta`).
"""

from __future__ import annotations

import math

import numpy as np

from .errors import ParameterError

__all__ = [
    "DEFAULT_HARMONICS", "EXCITATION_MARGIN", "MAX_MEMORY_BYTES", "MAX_MESH_FREQUENCY", "MAX_PERIOD_MULTIPLE",
    "MAX_PERIODS", "MAX_TOLERANCE", "MIN_TOLERANCE", "check_excited", "check_harmonics", "check_hb_memory",
    "check_int", "check_integration_size", "check_mesh_frequency", "check_period_multiple", "check_periodic",
    "check_positive",
    "check_state", "check_theta", "check_tolerance",
    "default_harmonics", "excitation_harmonics", "hb_memory_bytes", "resolve_harmonics",
]

#: Mesh frequencies are in units of omega_c, near which the natural frequencies lie; a run at
#: 10^4 omega_c resolves nothing of the train (and 1e308 overflows the first sine).
MAX_MESH_FREQUENCY = 1e4
#: ... and one at 10^-4 omega_c is quasi-static, with mesh periods CVODES cannot step through
#: (1e-300 makes its first step vanish: t + h == t).
MIN_MESH_FREQUENCY = 1e-4
#: Longer periods than 64 excitation periods are not told apart from aperiodic motion by the
#: period detection, and a harmonic-balance system that long is beyond use.
MAX_PERIOD_MULTIPLE = 64
#: Mesh periods of one integration (transient plus record): about an hour of CVODES at the
#: machine's pace, beyond which a run is a mistake, not a study.
MAX_PERIODS = 10_000_000
#: Integrator tolerances: looser than 1e-3 the "steady motion" is noise (rtol = 10 gave a 1T
#: with p2 = -49820); tighter than 1e-14 is below double precision.
MAX_TOLERANCE = 1e-3
MIN_TOLERANCE = 1e-14
#: The largest allocation a single harmonic-balance or integration set-up may need.
MAX_MEMORY_BYTES = 4 << 30
#: Harmonics of a harmonic balance whose count the caller did not choose, on a train whose
#: excitation repeats every mesh period (12 orders of the mesh frequency: within 1e-9 of the
#: exact orbit in contact, docs/stability.md).
DEFAULT_HARMONICS = 12
#: The default count reaches this multiple of the highest excitation frequency: on a train whose
#: excitation repeats every b > 1 mesh periods the series must reach past its mesh frequencies
#: (harmonic b of Lambda/b) to their harmonics and combination tones.  On the 23/62, 19/71
#: reducer (b = 62) at Lambda = 0.6, 3 gave r.m.s. 3.8e-3 off long integration, 4 within 5e-4.
EXCITATION_MARGIN = 4


def _gib(n: float) -> str:
    return f"{n / 2**30:.3g} GiB"


def check_positive(value, name: str, *, what: str = "a positive number") -> float:
    """A finite number > 0, as float; ParameterError "<name> must be <what>" otherwise (no range limit)."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be a positive number, got {value!r}") from None
    if not math.isfinite(v) or v <= 0:
        raise ParameterError(f"{name} must be {what}, got {value!r}")
    return v


def check_int(value, name: str, *, minimum: int) -> int:
    """An integer (not a bool) >= minimum, as int; ParameterError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {value!r}")
    if int(value) < minimum:
        raise ParameterError(f"{name} must be an integer >= {minimum}, got {int(value)}")
    return int(value)


def check_state(system, value, name: str = "initial_state") -> np.ndarray:
    """A state [p; p'] of a system (``system.n_state`` finite numbers), as a float array; ParameterError otherwise."""
    n = system.n_state
    try:
        x = np.asarray(value, dtype=float)
    except (TypeError, ValueError):
        raise ParameterError(f"{name} must be {n} numbers {list(system.state_names)}, got {value!r}") from None
    if x.shape != (n,):
        raise ParameterError(f"{name} must be {n} numbers {list(system.state_names)}, got an array of shape {x.shape}")
    if not np.all(np.isfinite(x)):
        raise ParameterError(f"{name} must be finite, got {x.tolist()}")
    return x


def check_theta(system, theta) -> np.ndarray:
    """A parameter vector of a system's layout (default ``system.theta``), contiguous; ParameterError otherwise."""
    if theta is None:
        return np.ascontiguousarray(system.theta, dtype=float)
    try:
        th = np.asarray(theta, dtype=float).ravel()
    except (TypeError, ValueError):
        raise ParameterError(f"theta must be {system.layout.size} numbers, got {theta!r}") from None
    if th.size != system.layout.size:
        raise ParameterError(f"theta must have {system.layout.size} entries (the system's layout), got {th.size}")
    if not np.all(np.isfinite(th)):
        raise ParameterError("theta must be finite")
    return np.ascontiguousarray(th)


def check_mesh_frequency(value, name: str = "mesh_frequency") -> float:
    """A mesh frequency in [MIN_MESH_FREQUENCY, MAX_MESH_FREQUENCY], as float; ParameterError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a positive number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and 0 < x <= MAX_MESH_FREQUENCY):
        raise ParameterError(f"{name} must be in (0, {MAX_MESH_FREQUENCY:g}] (units of omega_c, near which the "
                             f"natural frequencies lie), got {value!r}")
    if x < MIN_MESH_FREQUENCY:
        raise ParameterError(f"{name} must be at least {MIN_MESH_FREQUENCY:g} (units of omega_c; below it a mesh "
                             f"period is too long to integrate), got {value!r}")
    return x


def check_period_multiple(value, name: str = "period_multiple") -> int:
    """An integer in [1, MAX_PERIOD_MULTIPLE]; ParameterError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)) or not 1 <= value <= MAX_PERIOD_MULTIPLE:
        raise ParameterError(f"{name} must be an integer from 1 to {MAX_PERIOD_MULTIPLE} (longer periods are not "
                             f"told from aperiodic motion), got {value!r}")
    return int(value)


def check_periodic(system, what: str) -> None:
    """Refuse a periodic solver (``what``: "harmonic balance", "shooting", ...) on a quasi-periodic system.

    A train whose mesh frequencies have no short common period (hunting-tooth counts) has
    several base frequencies (``system.base_frequencies``): its excitation never repeats, its
    steady motions are quasi-periodic, and a periodic solver would treat one stroboscopic period
    as if it closed.  Raises ParameterError naming the model and its base frequencies; returns
    None for a periodic system (or an object without base frequencies).
    """
    if not getattr(system, "is_quasi_periodic", False):
        return
    bases = ", ".join(str(f.numerator) if f.denominator == 1 else f"{f.numerator}/{f.denominator}"
                      for f in system.base_frequencies)
    raise ParameterError(
        f"{what} finds periodic motions, but model {system.name!r} has base frequencies {bases} (multiples of the "
        "reference mesh frequency): its mesh frequencies have no common period, so its steady motions are "
        "quasi-periodic; expected a periodic train (integrate this one: gear_casadi.simulate or an NI sweep)")


def check_tolerance(value, name: str) -> float:
    """An integrator tolerance in [MIN_TOLERANCE, MAX_TOLERANCE]; ParameterError otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise ParameterError(f"{name} must be a positive number, got {value!r}")
    x = float(value)
    if not (math.isfinite(x) and MIN_TOLERANCE <= x <= MAX_TOLERANCE):
        raise ParameterError(f"{name} must be in [{MIN_TOLERANCE:g}, {MAX_TOLERANCE:g}] (looser is noise, tighter is "
                             f"below double precision), got {value!r}")
    return x


def hb_memory_bytes(n_dof: int, harmonics: int, samples: int, *, model_instructions: int = 0) -> float:
    """Peak memory of a harmonic-balance set-up (bytes), an upper bound measured against the real peak.

    Four parts, each calibrated on the peak resident size of a fresh process building and solving
    the system (tests/test_excitation_coverage.py checks the bound against one):

    * the DFT matrices of Q samples and 2R+1 coefficients, in the reference MX graph and in the
      numpy plan of the evaluator (synthesis with its derivatives, analysis, spectral sums);
    * the Galerkin gathers: index arrays of (2R+1)^2 entries per pair of coordinates;
    * the model at the Q samples as one SX algorithm (the virtual machine's), about
      ``model_instructions`` (of the acceleration Function) times two per sample;
    * the dense Jacobian of N(2R+1) unknowns, a few copies (the evaluator's, the solver's, its LU).
    """
    nc = 2 * harmonics + 1
    n = n_dof * nc
    dft = samples * nc * (300.0 + 60.0 * n_dof)
    gathers = nc * nc * (250.0 + 64.0 * n_dof * n_dof)
    model = 1200.0 * model_instructions * samples
    dense = 32.0 * n * n
    return dft + gathers + model + dense


def check_hb_memory(n_dof: int, harmonics: int, samples: int, *, model_instructions: int = 0) -> None:
    """Refuse a harmonic-balance system whose memory estimate exceeds MAX_MEMORY_BYTES."""
    need = hb_memory_bytes(n_dof, harmonics, samples, model_instructions=model_instructions)
    if need > MAX_MEMORY_BYTES:
        raise ParameterError(
            f"harmonics = {harmonics} (with {samples} samples, {n_dof} coordinates) would need about {_gib(need)} "
            f"for the harmonic-balance system of {n_dof * (2 * harmonics + 1)} unknowns; expected at most "
            f"{_gib(MAX_MEMORY_BYTES)}: use fewer harmonics or samples")


def excitation_harmonics(system, period_multiple: int = 1) -> tuple[tuple[str, int], ...]:
    """Where the excitation of a system sits in a harmonic balance of its eta-T motions.

    Returns ``((source, r), ...)``, one per excitation present: every element with a non-zero
    stiffness or transmission-error harmonic (its lowest live order h at its frequency ratio n_e:
    ``r = h n_e eta b``) and every coordinate with a non-zero force harmonic (``r = l eta b``),
    r in units of the harmonic-balance fundamental ``Lambda / (eta b)``, b the excitation period.
    A series of R harmonics sees none of the excitation of a source with r > R.
    """
    check_periodic(system, "periodic harmonic balance")
    names = dict(system.layout.entries)
    th = system.layout.unpack(np.asarray(system.theta, dtype=float))
    unit = int(period_multiple) * int(system.excitation_period)
    out: list[tuple[str, int]] = []

    def index(frequency: float, what: str) -> int:
        r = frequency * unit
        k = int(round(r))
        if abs(r - k) > 1e-6 * max(1.0, abs(r)):
            raise ParameterError(f"{system.name}: {what} at {frequency:g} Lambda does not repeat every "
                                 f"{system.excitation_period} mesh periods (the excitation period); expected "
                                 "frequency ratios of integers")
        return k

    def first(coefficients) -> int:
        # the lowest live order is the source's frequency: a series that reaches it sees the source
        # (its higher orders act through the sampled product, their response is truncated as any)
        c = np.asarray(coefficients, dtype=float).reshape(-1, 2)
        live = np.flatnonzero(np.any(c != 0.0, axis=1))
        return int(live[0]) + 1 if live.size else 0

    elements = tuple(getattr(system, "element_names", ()) or ())
    ratio = np.atleast_1d(th["frequency_ratio"]) if "frequency_ratio" in names else ()
    for e, n_e in enumerate(ratio):
        h = 0
        for key in ("stiffness_harmonics", "transmission_error_harmonics"):
            if key in names and np.size(th[key]):
                o = first(th[key][e])
                h = o if not h else (min(h, o) if o else h)
        if h and n_e != 0.0:
            name = elements[e] if e < len(elements) else f"element {e + 1}"
            out.append((f"mesh {name}", index(h * float(n_e), f"the excitation of {name}")))
    if "force_harmonics" in names and np.size(th["force_harmonics"]):
        coords = tuple(system.coordinate_names)
        for i, f in enumerate(th["force_harmonics"]):
            lh = first(f)
            if lh:
                out.append((f"force on {coords[i]}", index(float(lh), f"the force on {coords[i]}")))
    return tuple(out)


def default_harmonics(system, period_multiple: int = 1) -> int:
    """The harmonic count to use when the caller did not choose one.

    DEFAULT_HARMONICS on a train whose excitation repeats every mesh period; on one whose excitation
    sits higher in the series (excitation period b > 1, high orders of stiffness, error or force),
    EXCITATION_MARGIN times its highest source frequency (in harmonics of the fundamental), so that the series reaches past every excitation
    frequency to its harmonics and combination tones.
    """
    top = max((r for _, r in excitation_harmonics(system, period_multiple)), default=0)
    return max(DEFAULT_HARMONICS, EXCITATION_MARGIN * top)


def _fundamental(system, period_multiple: int) -> str:
    unit = int(period_multiple) * int(system.excitation_period)
    return "Lambda" if unit == 1 else f"Lambda/{unit}"


def check_harmonics(system, harmonics, period_multiple: int = 1, name: str = "harmonics") -> int:
    """A harmonic count that can represent the system's excitation, as int; ParameterError otherwise.

    A series whose highest harmonic lies below an excitation frequency does not see that
    excitation at all: the balance would return an unexcited orbit (r.m.s. 0) as converged.
    """
    if isinstance(harmonics, bool) or not isinstance(harmonics, (int, np.integer)) or harmonics < 1:
        raise ParameterError(f"{name} must be a positive integer, got {harmonics!r}")
    R = int(harmonics)
    missed = [(src, r) for src, r in excitation_harmonics(system, period_multiple) if r > R]
    if missed:
        top = max(r for _, r in missed)
        where = ", ".join(f"{src} at harmonic {r}" for src, r in missed)
        raise ParameterError(
            f"{name} = {R} of {_fundamental(system, period_multiple)} cannot represent the excitation of "
            f"{system.name} (it repeats every {system.excitation_period} mesh periods): {where}; expected "
            f"{name} >= {top} (the default for this model is {default_harmonics(system, period_multiple)})")
    return R


def resolve_harmonics(system, harmonics, period_multiple: int = 1, name: str = "harmonics") -> tuple[int, str | None]:
    """``(R, note)``: ``harmonics`` checked (:func:`check_harmonics`), or for None the default count.

    ``note`` says when the default differs from DEFAULT_HARMONICS and why (for the output); None otherwise.
    """
    if harmonics is not None:
        return check_harmonics(system, harmonics, period_multiple, name), None
    R = default_harmonics(system, period_multiple)
    if R == DEFAULT_HARMONICS:
        return R, None
    where = ", ".join(f"{src} at harmonic {r}" for src, r in excitation_harmonics(system, period_multiple))
    return R, (f"harmonics raised from {DEFAULT_HARMONICS} to {R} of {_fundamental(system, period_multiple)} to "
               f"represent the excitation ({where}; {EXCITATION_MARGIN} x the highest)")


def check_integration_size(periods: int, transient: int, samples_per_period: int, n_state: int) -> None:
    """Refuse an integration longer than MAX_PERIODS or whose record exceeds MAX_MEMORY_BYTES."""
    if periods + transient > MAX_PERIODS:
        raise ParameterError(f"periods + transient = {periods + transient} mesh periods; expected at most "
                             f"{MAX_PERIODS} (hours of integration): record less or in several runs")
    need = 8.0 * periods * samples_per_period * n_state * 3  # record, its copy, the analysis
    if need > MAX_MEMORY_BYTES:
        raise ParameterError(f"recording {periods} periods at {samples_per_period} samples each would need about "
                             f"{_gib(need)}; expected at most {_gib(MAX_MEMORY_BYTES)}: record fewer periods or "
                             "samples")


def check_excited(system) -> None:
    """Refuse harmonic balance on a system with no excitation at all.

    With zero mean force and no force or transmission-error harmonics, every state inside
    the backlash is an equilibrium: the periodic solution is a continuum and the Jacobian is
    singular at every frequency.
    """
    names = dict(system.layout.entries)
    if not {"force", "force_harmonics", "transmission_error_harmonics"} <= set(names):
        return
    th = np.asarray(system.theta, dtype=float)
    if any(np.any(th[system.layout.slice(k)]) for k in ("force", "force_harmonics", "transmission_error_harmonics")):
        return
    raise ParameterError(
        f"{system.name}: the model has no excitation (zero mean force and no force or transmission-error "
        "harmonics), so every state inside the backlash is an equilibrium and the harmonic-balance Jacobian is "
        "singular at every frequency; expected a load (a torque) or an excitation")
