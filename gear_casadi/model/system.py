"""Equations of motion as CasADi graphs.

The solvers of gear_casadi (harmonic balance, continuation, Floquet
stability, shooting, integration) never look inside a model: they use a
:class:`MechanicalSystem`, i.e. a mass-normalised second-order system

    p'' = a(p, p', t; Lambda, theta),        p in R^N,

frozen into ``casadi.Function``s with named inputs, plus the list of its
switching surfaces (where the right-hand side is continuous but not smooth).
``theta`` is the flat vector of every model parameter, so one built Function
serves a whole frequency sweep or parameter study; :class:`ParameterLayout`
maps names to slices of it.

:func:`build_system` builds every model from the general dimensionless form of
:class:`~gear_casadi.model.parameters.SystemParameters`,

    q'' + D Gamma q' + W diag(kappa(t)) g(Gamma q) = f(t),

which every model form reduces to: the paper's two-mesh train of Eq. (5a)-(6d)
(W = omega_ij^2, D = 2 zeta_ij omega_ij; :func:`two_mesh_system`) and any train
declared as a topology (:mod:`gear_casadi.model.topology`, :mod:`gear_casadi.model.kinematics`).  No equation is typed
in per topology.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, replace
from fractions import Fraction
from typing import Mapping

import casadi as ca
import numpy as np

from ..errors import ParameterError
from .excitation import ExcitationBases, excitation_bases, fraction_label
from .parameters import DimensionlessParameters, SystemParameters
from .validation import MAX_RATIO_TERM

__all__ = ["MechanicalSystem", "ParameterLayout", "as_system", "build_system", "dead_zone", "system_layout", "theta_index",
           "two_mesh_system"]


@dataclass(frozen=True)
class ParameterLayout:
    """Names and shapes of the entries of the flat parameter vector theta."""

    entries: tuple[tuple[str, tuple[int, ...]], ...]

    @property
    def size(self) -> int:
        return sum(int(np.prod(s)) for _, s in self.entries)

    @property
    def names(self) -> tuple[str, ...]:
        return tuple(n for n, _ in self.entries)

    def slice(self, name: str) -> slice:
        start = 0
        for n, shape in self.entries:
            stop = start + int(np.prod(shape))
            if n == name:
                return slice(start, stop)
            start = stop
        raise ParameterError(f"unknown parameter {name!r}; expected one of {', '.join(self.names)}")

    def shape(self, name: str) -> tuple[int, ...]:
        for n, shape in self.entries:
            if n == name:
                return shape
        raise ParameterError(f"unknown parameter {name!r}; expected one of {', '.join(self.names)}")

    def pack(self, values: Mapping[str, object]) -> np.ndarray:
        theta = np.zeros(self.size)
        for name, shape in self.entries:
            if name not in values:
                raise ParameterError(f"parameter {name!r} missing")
            arr = np.asarray(values[name], dtype=float)
            if arr.shape != shape:
                raise ParameterError(f"parameter {name!r}: expected shape {shape}, got {arr.shape}")
            theta[self.slice(name)] = arr.ravel()
        return theta

    def unpack(self, theta) -> dict[str, np.ndarray]:
        theta = np.asarray(theta, dtype=float).ravel()
        return {n: theta[self.slice(n)].reshape(s) for n, s in self.entries}

    def split(self, theta_sym):
        """Symbolic view: name -> CasADi expression (vectors, row-major matrices flattened)."""
        return {n: theta_sym[self.slice(n)] for n, _ in self.entries}


@dataclass(frozen=True)
class MechanicalSystem:
    """A mass-normalised N-DOF system ``p'' = a(p, p', t; Lambda, theta)``.

    Functions (all with named inputs and outputs):

    * ``acceleration``: ``(p[N], v[N], t, mesh_frequency, theta) -> (a[N])``
    * ``rhs``: ``(x[2N], t, mesh_frequency, theta) -> (xdot[2N])`` with x = [p; v]
    * ``rhs_jacobian``: same inputs ``-> (A[2N x 2N])``, d xdot / d x
    * ``switching``: ``(p[N], theta) -> (s[S])``; the right-hand side is smooth
      wherever no entry of s changes sign (dead-zone edges p_i = +-b_i).

    * ``torus_acceleration``: ``(p[N], v[N], phases[B], mesh_frequency, theta) -> (a[N])``,
      the same equations with the excitation on the torus of the B base phases: each
      element's stiffness and transmission error at its integer multiple of its base's
      phase (the error's time derivatives at its true frequency), the force harmonics at
      the reference base.  At ``phases_b = base_frequencies[b] * Lambda * t`` it equals
      ``acceleration(p, v, t, Lambda, theta)``; ``torus_element_force`` likewise
      ``element_force``.

    ``excitation_period`` is the common period of every excitation in mesh
    periods 2*pi/Lambda (the denominator of the frequency ratio); an eta-T motion
    has period ``eta * excitation_period * 2*pi/Lambda``.  For a quasi-periodic
    system (``is_quasi_periodic``: several ``base_frequencies``) it is the period of
    the reference mesh's group, the stroboscopic period of an integration.
    """

    name: str
    n_dof: int
    coordinate_names: tuple[str, ...]
    layout: ParameterLayout
    theta: np.ndarray
    excitation_period: int
    acceleration: ca.Function
    rhs: ca.Function
    rhs_jacobian: ca.Function
    switching: ca.Function
    forcing_scale: float = 1.0  # typical size of the right-hand side, for scaled residual norms
    static_guess: np.ndarray | None = None  # a static configuration p, to start Newton from
    element_names: tuple[str, ...] = ()  # the meshes and couplings whose deflections carry the dead zones
    element_force: ca.Function | None = None  # (p, v, t, mesh_frequency, theta) -> element forces / (k_e s_e)
    # (t, mesh_frequency, theta) -> s0: a time-dependent part of the switching functions
    # (switching(p) + s0(t)); None when they depend on p only (every model but a train with
    # closed loops and transmission errors)
    switching_offset: ca.Function | None = None
    # The harmonic-balance samples per period should be a multiple of this: the meshes'
    # phases are multiples of 1/sample_multiple of a period (sequentially phased planets:
    # 1/N), and a sampled dead zone keeps the symmetry of their motions only on such a grid.
    sample_multiple: int = 1
    # The base frequencies of the excitation (gear_casadi.model.excitation); None for a system
    # built by hand, read as one base 1/excitation_period.
    excitation: ExcitationBases | None = None
    # (p, v, phases[B], mesh_frequency, theta) -> a: the equations on the torus of the base
    # phases, each element at its multiple of its base's phase (see torus_acceleration below).
    torus_acceleration: ca.Function | None = None
    torus_element_force: ca.Function | None = None  # the same -> element forces / (k_e s_e)
    # The sizes and element map the graphs were built for (for a rebuild of the torus graphs).
    structure: tuple | None = None

    def __post_init__(self):
        if self.static_guess is None:
            object.__setattr__(self, "static_guess", np.zeros(self.n_dof))

    @property
    def base_frequencies(self) -> tuple[Fraction, ...]:
        """The base frequencies of the excitation, multiples of the reference mesh frequency Lambda.

        A periodic train has one, ``Fraction(1, excitation_period)``; a train whose mesh
        frequencies have no short common period (hunting-tooth counts) has several, e.g.
        (1, 19/67): every element's excitation is an integer multiple of exactly one of them.
        """
        if self.excitation is None:
            return (Fraction(1, int(self.excitation_period)),)
        return self.excitation.frequencies

    @property
    def is_quasi_periodic(self) -> bool:
        """More than one base frequency: the excitation never repeats, steady motions are quasi-periodic."""
        return len(self.base_frequencies) > 1

    @property
    def n_state(self) -> int:
        return 2 * self.n_dof

    @property
    def state_names(self) -> tuple[str, ...]:
        return self.coordinate_names + tuple(f"{c}'" for c in self.coordinate_names)

    def parameter(self, name: str) -> np.ndarray:
        return self.layout.unpack(self.theta)[name]

    def with_parameters(self, **values) -> "MechanicalSystem":
        """The same graphs with some entries of theta replaced (shapes must match).

        A new ``frequency_ratio`` regroups the excitation (``excitation_period``, the bases and
        the torus graphs follow); ParameterError when it would change the base frequencies of a
        quasi-periodic system or make a periodic one quasi-periodic (build it again from its model).
        """
        d = self.layout.unpack(self.theta)
        for k, v in values.items():
            shape = self.layout.shape(k)
            arr = np.broadcast_to(np.asarray(v, dtype=float), shape) if np.ndim(v) == 0 else np.asarray(v, dtype=float)
            if arr.shape != shape:
                raise ParameterError(f"parameter {k!r}: expected shape {shape}, got {arr.shape}")
            d[k] = arr
        changes = {"theta": self.layout.pack(d)}
        if "frequency_ratio" in values:
            changes.update(self._regrouped(np.atleast_1d(d["frequency_ratio"])))
        return replace(self, **changes)

    def _regrouped(self, values: np.ndarray) -> dict:
        """The fields that follow the frequency ratios: excitation period, bases and torus graphs.

        A ratio equal to the current one keeps its exact Fraction; a new one must be a ratio of
        integers up to MAX_RATIO_TERM.  Raises ParameterError when the change would alter the
        base frequencies of a quasi-periodic system (or make a periodic one quasi-periodic): its
        grouping is part of its graphs.
        """
        old = (self.excitation.element_bases if self.excitation is not None else ())
        current = self.layout.unpack(self.theta)["frequency_ratio"]
        known = self._ratios()
        ratios = []
        for i, x in enumerate(values):
            if known is not None and float(x) == float(current[i]):
                ratios.append(known[i])
                continue
            ratio = Fraction(float(x)).limit_denominator(MAX_RATIO_TERM)
            if abs(float(ratio) - float(x)) > 1e-12:
                raise ParameterError(f"frequency_ratio must hold ratios of integers up to {MAX_RATIO_TERM}, "
                                     f"got {float(x)!r}")
            ratios.append(ratio)
        bases = excitation_bases(ratios)
        if self.is_quasi_periodic or bases.is_quasi_periodic:
            if self.excitation is None or bases != self.excitation:
                now = ", ".join(fraction_label(f) for f in self.base_frequencies)
                new = ", ".join(bases.labels)
                raise ParameterError(
                    f"frequency_ratio: the new ratios {', '.join(fraction_label(r) for r in ratios)} would change the "
                    f"base frequencies of {self.name!r} from ({now}) to ({new}) (multiples of the reference mesh "
                    "frequency); a quasi-periodic system's grouping of its meshes onto base frequencies is part of "
                    "its graphs: expected ratios that keep them, or build the system again from its model")
        out = {"excitation_period": bases.reference_multiple}
        if self.excitation is not None:
            out["excitation"] = bases
            if self.structure is not None and bases.element_bases != old:
                out["torus_acceleration"], out["torus_element_force"] = _torus_functions(
                    *self.structure, bases.element_bases, bases.reference_multiple, bases.count)
        return out

    def _ratios(self) -> tuple[Fraction, ...] | None:
        """The exact frequency ratios of the elements (from the bases), or None for a hand-built system."""
        if self.excitation is None:
            return None
        return tuple(self.excitation.element_frequency(i) for i in range(len(self.excitation.element_bases)))


def dead_zone(p, b):
    """Eq. (5b) exactly: p - b above b, 0 inside [-b, b], p + b below -b."""
    return p - ca.fmin(ca.fmax(p, -b), b)


def system_layout(N: int, E: int, K: int, L: int, M: int) -> ParameterLayout:
    """The theta layout of a system with N coordinates, E elements and K, L, M harmonics."""
    return ParameterLayout((
        ("stiffness_matrix", (N, E)),
        ("damping_matrix", (N, E)),
        ("force", (N,)),
        ("backlash", (E,)),
        ("frequency_ratio", (E,)),
        ("stiffness_harmonics", (E, K, 2)),
        ("force_harmonics", (N, L, 2)),
        ("transmission_error_harmonics", (E, M, 2)),
        ("element_damping", (E,)),
    ))


def _fourier_sum(coeffs, h_count: int, angle):
    """sum_h [c_h cos(angle(h)) + s_h sin(angle(h))] for flat coefficients [c_1, s_1, c_2, ...]; h = 1..h_count."""
    total = 0
    for h in range(h_count):
        a = angle(h + 1)
        total = total + coeffs[2 * h] * ca.cos(a) + coeffs[2 * h + 1] * ca.sin(a)
    return total


def _equations(N: int, E: int, K: int, L: int, M: int, gamma: tuple | None, coordinate_elements: tuple | None,
               p, v, lam, theta, element_angle, torque_angle) -> dict:
    """The equations of motion as CasADi expressions, the excitation given by its angles.

    ``element_angle(e, h)`` is the angle of harmonic h of element e's stiffness and error
    (h times the element's phase), ``torque_angle(l)`` that of harmonic l of the forces (at l
    Lambda); the errors' time derivatives are taken at each element's true frequency
    ``frequency_ratio[e] Lambda``.  Returns a dict of expressions: ``a`` (accelerations),
    ``force`` (element forces / (k_e s_e)), ``geometry`` (deflections less the errors' offset),
    ``offset`` (None, or the errors' offset of a train with closed loops).
    """
    layout = system_layout(N, E, K, L, M)
    th = layout.split(theta)
    W = ca.reshape(th["stiffness_matrix"], E, N).T  # row-major (N, E)
    D = ca.reshape(th["damping_matrix"], E, N).T
    b = th["backlash"]
    G = None if gamma is None else ca.DM(np.array(gamma, dtype=float).reshape(E, N))
    delta = p if G is None else ca.mtimes(G, p)
    delta_dot = v if G is None else ca.mtimes(G, v)

    kappa, error, err, err_dot = [], [], [], []
    for e in range(E):
        w_e = th["frequency_ratio"][e] * lam  # the element's own (mesh) frequency
        kappa.append(1 + _fourier_sum(th["stiffness_harmonics"][2 * K * e: 2 * K * (e + 1)], K,
                                      lambda h, e=e: element_angle(e, h)))
        # e'' of e(t) = sum_h [c cos(h w t) + s sin(h w t)] is -sum_h (h w)^2 [...]
        te = th["transmission_error_harmonics"][2 * M * e: 2 * M * (e + 1)]
        e0, e1, e_dd = 0, 0, 0
        for h in range(M):
            wh = (h + 1) * w_e
            angle = element_angle(e, h + 1)
            cs, sn = ca.cos(angle), ca.sin(angle)
            e0 = e0 + te[2 * h] * cs + te[2 * h + 1] * sn
            e1 = e1 + wh * (te[2 * h + 1] * cs - te[2 * h] * sn)
            e_dd = e_dd - wh**2 * (te[2 * h] * cs + te[2 * h + 1] * sn)
        error.append(e_dd)
        err.append(e0)
        err_dot.append(e1)
    offset = None
    if G is not None and coordinate_elements is not None and M:
        # A train with closed loops: the coordinates are the deflections of a spanning tree,
        # errors included; every other element's deflection is Gamma q plus its own error
        # less the errors the tree's carry into it.
        Gn = np.array(gamma, dtype=float).reshape(E, N)
        ec = ca.vertcat(*[err[i] for i in coordinate_elements])
        ec_dot = ca.vertcat(*[err_dot[i] for i in coordinate_elements])
        offset = ca.vertcat(*err) - ca.mtimes(ca.DM(Gn), ec)
        offset_dot = ca.vertcat(*err_dot) - ca.mtimes(ca.DM(Gn), ec_dot)
        delta = delta + offset
        delta_dot = delta_dot + offset_dot
    g = ca.vertcat(*[dead_zone(delta[e], b[e]) for e in range(E)])
    kg = ca.vertcat(*[kappa[e] * g[e] for e in range(E)])
    force = []
    for i in range(N):
        f = th["force"][i] + _fourier_sum(th["force_harmonics"][2 * L * i: 2 * L * (i + 1)], L, torque_angle)
        if G is None:
            f = f + error[i]  # in a tree train the coordinate is the deflection, error included
        elif coordinate_elements is not None:
            f = f + error[coordinate_elements[i]]  # the coordinate is its element's deflection
        force.append(f)
    a = ca.vertcat(*force) - ca.mtimes(D, delta_dot) - ca.mtimes(W, kg)
    # The switching surfaces in p: delta_e(p, t) -+ b_e less the errors' offset (added back by
    # switching_offset, which only a train with closed loops and transmission errors has).
    geo = delta if offset is None else delta - offset
    # Element forces relative to k_e s_e: kappa g + (c omega_c / k) delta' (the dynamic mesh force).
    return {"a": a, "force": kg + th["element_damping"] * delta_dot, "geometry": geo, "offset": offset,
            "backlash": b}


@functools.lru_cache(maxsize=64)
def _system_functions(N: int, E: int, K: int, L: int, M: int, gamma: tuple | None,
                      coordinate_elements: tuple | None = None):
    """Build the CasADi Functions once per structure (sizes and element map)."""
    layout = system_layout(N, E, K, L, M)
    p = ca.SX.sym("p", N)
    v = ca.SX.sym("v", N)
    t = ca.SX.sym("t")
    lam = ca.SX.sym("mesh_frequency")
    theta = ca.SX.sym("theta", layout.size)
    ratio = layout.split(theta)["frequency_ratio"]
    eq = _equations(N, E, K, L, M, gamma, coordinate_elements, p, v, lam, theta,
                    lambda e, h: (h * (ratio[e] * lam)) * t, lambda h: (h * lam) * t)
    a, geo, offset, b = eq["a"], eq["geometry"], eq["offset"], eq["backlash"]

    acc = ca.Function("acceleration", [p, v, t, lam, theta], [a],
                      ["p", "v", "t", "mesh_frequency", "theta"], ["a"])
    x = ca.SX.sym("x", 2 * N)
    xdot = ca.vertcat(x[N:], acc(x[:N], x[N:], t, lam, theta))
    rhs = ca.Function("rhs", [x, t, lam, theta], [xdot], ["x", "t", "mesh_frequency", "theta"], ["xdot"])
    jac = ca.Function("rhs_jacobian", [x, t, lam, theta], [ca.jacobian(xdot, x)],
                      ["x", "t", "mesh_frequency", "theta"], ["A"])
    sw = ca.Function("switching", [p, theta],
                     [ca.vertcat(*[s for e in range(E) for s in (geo[e] - b[e], geo[e] + b[e])])],
                     ["p", "theta"], ["s"])
    sw_offset = None
    if offset is not None:
        sw_offset = ca.Function("switching_offset", [t, lam, theta],
                                [ca.vertcat(*[offset[e] for e in range(E) for _ in range(2)])],
                                ["t", "mesh_frequency", "theta"], ["s0"])
    fe = ca.Function("element_force", [p, v, t, lam, theta],
                     [eq["force"]], ["p", "v", "t", "mesh_frequency", "theta"], ["force"])
    return layout, acc, rhs, jac, sw, fe, sw_offset


@functools.lru_cache(maxsize=64)
def _torus_functions(N: int, E: int, K: int, L: int, M: int, gamma: tuple | None,
                     coordinate_elements: tuple | None, element_bases: tuple, reference_multiple: int,
                     n_bases: int):
    """The equations on the torus of the base phases: each element at its multiple of its base's phase.

    Returns ``(torus_acceleration, torus_element_force)``, both with inputs (p, v, phases[B],
    mesh_frequency, theta); built once per structure and grouping.
    """
    layout = system_layout(N, E, K, L, M)
    p = ca.SX.sym("p", N)
    v = ca.SX.sym("v", N)
    phases = ca.SX.sym("phases", n_bases)
    lam = ca.SX.sym("mesh_frequency")
    theta = ca.SX.sym("theta", layout.size)
    eq = _equations(N, E, K, L, M, gamma, coordinate_elements, p, v, lam, theta,
                    lambda e, h: (h * element_bases[e][1]) * phases[element_bases[e][0]],
                    lambda h: (h * reference_multiple) * phases[0])
    names = ["p", "v", "phases", "mesh_frequency", "theta"]
    acc = ca.Function("torus_acceleration", [p, v, phases, lam, theta], [eq["a"]], names, ["a"])
    fe = ca.Function("torus_element_force", [p, v, phases, lam, theta], [eq["force"]], names, ["force"])
    return acc, fe


def build_system(params: SystemParameters, *, name: str = "gear train") -> MechanicalSystem:
    """The equations of motion of ``params`` (general form, see SystemParameters) as a MechanicalSystem.

    The graphs are built once per structure (N, E, K, L, M and the element map) and cached;
    every coefficient is an entry of theta.  Raises ParameterError for inconsistent shapes.
    """
    N, E = params.n_dof, params.n_elements
    K = params.stiffness_harmonics.shape[1]
    L = params.force_harmonics.shape[1]
    M = params.transmission_error_harmonics.shape[1]
    if params.element_map is not None and params.coordinate_elements is None and M \
            and np.any(params.transmission_error_harmonics):
        raise ParameterError("transmission errors with an element map need coordinate_elements (the element "
                             "each coordinate is)")
    gamma = None if params.element_map is None else tuple(np.asarray(params.element_map, dtype=float).ravel())
    ce = None if params.element_map is None or params.coordinate_elements is None else \
        tuple(int(i) for i in params.coordinate_elements)
    layout, acc, rhs, jac, sw, fe, sw_offset = _system_functions(N, E, K, L, M, gamma, ce)
    bases = params.excitation
    if len(bases.element_bases) != E:
        raise ParameterError(f"frequency_ratios must have one ratio per element ({E}), got {len(bases.element_bases)}")
    structure = (N, E, K, L, M, gamma, ce)
    torus_acc, torus_fe = _torus_functions(*structure, bases.element_bases, bases.reference_multiple, bases.count)
    theta = layout.pack({
        "stiffness_matrix": params.stiffness_matrix,
        "damping_matrix": params.damping_matrix,
        "force": params.force,
        "backlash": params.backlash,
        "frequency_ratio": np.array([float(r) for r in params.frequency_ratios]),
        "stiffness_harmonics": params.stiffness_harmonics,
        "force_harmonics": params.force_harmonics,
        "transmission_error_harmonics": params.transmission_error_harmonics,
        "element_damping": params.element_damping,
    })
    W = np.asarray(params.stiffness_matrix, dtype=float)
    scale = float(max(1e-3, np.max(np.abs(params.force)), np.max(np.abs(W) * params.backlash[None, :])))
    # Every element in contact on the flank its static load presses: Gamma q = g + b sign(g).
    g_static = params.static_deflection()
    target = g_static + np.sign(g_static) * params.backlash
    static = target if params.element_map is None else np.linalg.lstsq(params.gamma, target, rcond=None)[0]
    return MechanicalSystem(
        name=name, n_dof=N, coordinate_names=tuple(params.coordinate_names), layout=layout, theta=theta,
        excitation_period=params.excitation_period, acceleration=acc, rhs=rhs, rhs_jacobian=jac,
        switching=sw, forcing_scale=scale, static_guess=static,
        element_names=tuple(params.element_names), element_force=fe, switching_offset=sw_offset,
        excitation=bases, torus_acceleration=torus_acc, torus_element_force=torus_fe, structure=structure,
    )


def two_mesh_system(params: DimensionlessParameters, *, name: str = "two-mesh gear train") -> MechanicalSystem:
    """The paper's system, Eq. (5a): coordinates p1, p2 (relative mesh displacements)."""
    return build_system(params.system_parameters(), name=name)


def as_system(model_or_system, *, name: str | None = None) -> MechanicalSystem:
    """The MechanicalSystem of a model (anything with a ``system()`` method) or the system itself.

    Every entry point that takes "a model or a system" reads it through this.  Raises
    ParameterError for anything else (naming the argument ``name`` when given).
    """
    if isinstance(model_or_system, MechanicalSystem):
        return model_or_system
    system = getattr(model_or_system, "system", None)
    if callable(system):
        built = system()
        if isinstance(built, MechanicalSystem):
            return built
    if name is not None:
        raise ParameterError(f"{name} must be a MechanicalSystem or a GearTrainModel, "
                             f"got {type(model_or_system).__name__}")
    raise ParameterError(f"expected a GearTrainModel or MechanicalSystem, got {type(model_or_system).__name__}")


def theta_index(system: MechanicalSystem, parameter: str) -> int:
    """The flat index into theta of a named entry: ``"force[1]"``, ``"zeta[0,1]"``, ``"backlash"`` (size 1 only).

    Raises ParameterError naming the parameter for an unknown name, an index outside its
    shape, or a name of several entries given without an index.
    """
    name, _, rest = parameter.partition("[")
    try:
        sl = system.layout.slice(name)
        shape = system.layout.shape(name)
    except ParameterError as exc:
        raise ParameterError(f"parameter {parameter!r}: {exc}") from None
    if rest:
        try:
            idx = tuple(int(i) for i in rest.rstrip("]").split(","))
            flat = int(np.ravel_multi_index(idx, shape))
        except (ValueError, TypeError):
            raise ParameterError(f"parameter {parameter!r}: expected an index within shape {shape}") from None
        return sl.start + flat
    if sl.stop - sl.start != 1:
        raise ParameterError(f"parameter {parameter!r} has shape {shape}; name one entry, e.g. {name}[0]")
    return sl.start
