"""``gear-casadi info MODEL``: the reduction of a model to its dimensionless equations, and what it derives."""

from __future__ import annotations

import numpy as np

from ..model.rotations import natural_modes
from ..model.kinematics import fraction_text
from ._common import add_model_argument, print_json, read_model


def register(sub) -> None:
    p = sub.add_parser("info", help="print the dimensionless parameters and natural frequencies of a model")
    add_model_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=run)


def model_summary(model) -> dict:
    """Everything ``info`` reports, as a JSON-ready dictionary.

    For every form: ``dof``, ``coordinates``, ``elements`` (name and kind), the general
    dimensionless form (``stiffness_matrix`` W and ``damping_matrix`` D of q'' + D q' +
    W diag(kappa) g(q) = f, ``force``, ``backlash``, harmonics), ``natural_frequencies`` and
    ``mesh_frequency_ratios``, ``base_frequencies`` (the excitation's base frequencies as strings, multiples
    of the reference mesh frequency: ["1"] or ["1/62"] for a periodic train, ["1", "19/67"] for a
    quasi-periodic one) and ``mesh_bases`` (each mesh's base and integer multiple of it); with units also ``static_mesh_force`` (N; N m for couplings)
    and ``natural_frequencies_rad_s``.  The two-mesh forms add the Eq. (5) coefficients
    (``omega_squared``, ``zeta``, ``frequency_ratio``); the topology form its shafts,
    kinematics and torque balance.
    """
    sp = model.system_parameters
    out = {"name": model.name, "form": model.form, "source": model.source, "dof": sp.n_dof,
           "coordinates": list(sp.coordinate_names),
           "elements": [{"name": n, "kind": k} for n, k in zip(sp.element_names, model.element_kinds)],
           "stiffness_matrix": sp.stiffness_matrix.tolist(), "damping_matrix": sp.damping_matrix.tolist()}
    if model.parameters is not None:
        out.update(model.parameters.as_dict())
    else:
        out.update({"force": sp.force.tolist(), "backlash": sp.backlash.tolist(),
                    "stiffness_harmonics": sp.stiffness_harmonics.tolist(),
                    "force_harmonics": sp.force_harmonics.tolist(),
                    "transmission_error_harmonics": sp.transmission_error_harmonics.tolist()})
    out["natural_frequencies"] = sp.natural_frequencies.tolist()
    out["mesh_frequency_ratios"] = {n: fraction_text(r) for n, r, k in
                                    zip(sp.element_names, sp.frequency_ratios, model.element_kinds) if k == "mesh"}
    bases = sp.excitation
    out["base_frequencies"] = list(bases.labels)
    out["mesh_bases"] = {n: {"base": bases.labels[b], "multiple": m} for n, (b, m), k in
                         zip(sp.element_names, bases.element_bases, model.element_kinds) if k == "mesh"}
    red = model.reduction
    if model.form == "dimensional":
        out.update({
            "characteristic_frequency": red.characteristic_frequency,
            "characteristic_frequency_source": red.characteristic_frequency_source,
            "characteristic_length": red.characteristic_length,
            "equivalent_masses": red.equivalent_masses.tolist(),
            "omega_bar": red.omega_bar.tolist(),
            "output_torque": red.output_torque,
            "zeta_single_pair": red.zeta_single_pair.tolist(),
            "static_mesh_force": red.static_mesh_force.tolist(),
            "natural_frequencies_rad_s": red.natural_frequencies_rad_s.tolist(),
            "inertia": model.dimensional.inertia.tolist(),
            "inertia_source": model.dimensional.inertia_source,
        })
    elif model.form == "topology":
        free = set(red.free_shafts)
        inertia = dict(zip(red.free_shafts, red.shaft_inertia.tolist()))
        out.update({
            "characteristic_frequency": red.characteristic_frequency,
            "characteristic_frequency_source": red.characteristic_frequency_source,
            "characteristic_length": red.characteristic_length,
            "coupling_twist_scale": red.twist_scale,
            "shafts": [{"name": n, "fixed": n not in free, "inertia": inertia.get(n), "torque": float(t),
                        "speed_ratio": fraction_text(w)}
                       for n, t, w in zip(red.shaft_names, red.shaft_torque, red.shaft_speeds)],
            "balance": red.balance_shaft,
            "balanced": red.balanced,
            "net_power_per_unit_speed": red.net_power,
            "element_stiffness": red.element_stiffness.tolist(),
            "element_damping": red.element_damping.tolist(),
            "static_mesh_force": red.static_element_force.tolist(),
            "natural_frequencies_rad_s": red.natural_frequencies_rad_s.tolist(),
            "mesh_phases": dict(zip(sp.element_names, red.element_phases)),
            "mesh_orders": _mesh_orders(red),
        })
        if red.planet_names:
            out["planets"] = list(red.planet_names)
        if red.stages:
            out["stages"] = [_stage_summary(red, st) for st in red.stages]
        if sp.element_map is not None:
            out["coordinate_elements"] = [sp.element_names[i] for i in red.coordinate_elements]
            out["element_map"] = np.asarray(sp.element_map).tolist()
    modes = natural_modes(model)
    if modes is not None:
        out["mode_types"] = list(modes.types)
    return out


def _mesh_orders(red) -> dict:
    """Reference mesh periods per revolution of each turning shaft (the mesh order an encoder sees)."""
    rate = red.reference_mesh_rate
    return {n: float(rate / w) for n, w in zip(red.shaft_names, red.shaft_speeds) if w != 0}


def _stage_summary(red, st) -> dict:
    """A stage's kinematics, phases, load sharing."""
    speeds = dict(zip(red.shaft_names, red.shaft_speeds))
    senses = dict(zip(red.shaft_names, red.shaft_senses))
    signed = {m: float(speeds[s] * senses[s]) for m, s in
              (("sun", st.sun.shaft), ("ring", st.ring.shaft), ("carrier", st.carrier_shaft))}
    mesh = st.sun.teeth * abs(signed["sun"] - signed["carrier"])
    names = list(red.element_names)
    forces = {n: float(f) for n, f in zip(names, red.static_element_force) if n.startswith(st.name + ".")}
    sun_f = [forces[f"{st.name}.sun-planet{k + 1}"] for k in range(st.planet_count)]
    phases = {n: p for n, p in zip(names, red.element_phases) if n.startswith(st.name + ".")}
    from ..model.planetary import stage_phases

    return {
        "name": st.name, "sun": st.sun.shaft, "ring": st.ring.shaft, "carrier": st.carrier_shaft,
        "teeth": {"sun": st.sun.teeth, "planet": st.planet_teeth, "ring": st.ring.teeth},
        "planets": st.planet_count, "angles_deg": list(st.angles),
        "speeds": signed,  # signed, relative to the reference driver shaft
        "ratio_fixed_ring": float(st.ratio_fixed_ring),
        "mesh_frequency_per_speed": {m: (mesh / abs(w) if w else None) for m, w in signed.items()},
        "sun_ring_phase": stage_phases(st)[2],
        "mesh_phases": phases,
        "static_mesh_force": forces,
        "load_sharing": [f / sum(sun_f) if sum(sun_f) else None for f in sun_f],
    }


def _bases_line(s: dict) -> str:
    """Which meshes run on which base frequency, and whether the excitation is periodic."""
    on = {b: [] for b in s["base_frequencies"]}
    for name, d in s["mesh_bases"].items():
        on[d["base"]].append(name if d["multiple"] == 1 else f"{name} x{d['multiple']}")
    parts = "; ".join(f"{b}: {', '.join(names) or 'shaft torques only'}" for b, names in on.items())
    if len(on) == 1:
        return f"base frequency (x reference mesh frequency, periodic excitation): {parts}"
    return (f"base frequencies (x reference mesh frequency, {len(on)} without a common period: the steady motions "
            f"are quasi-periodic): {parts}")


def _fmt(a) -> str:
    return np.array2string(np.asarray(a), precision=6, separator=", ", suppress_small=False)


def run(args) -> int:
    model = read_model(args)
    s = model_summary(model)
    if args.json:
        print_json(s)
        return 0
    lines = [f"model: {s['name']} ({s['form']}, {s['source']})",
             f"degrees of freedom: {s['dof']} ({', '.join(s['coordinates'])})"]
    if model.form == "dimensional":
        r = model.reduction
        lines += [
            f"inertia [kg m^2] ({s['inertia_source']}): {_fmt(s['inertia'])}",
            f"equivalent masses m1, m2, m3 [kg] (Eq. 4a-c): {_fmt(r.equivalent_masses)}",
            f"omega_bar_ij [rad/s] (Eq. 4f-i): {_fmt(r.omega_bar)}",
            f"characteristic frequency omega_c [rad/s]: {r.characteristic_frequency:.6g} ({r.characteristic_frequency_source};"
            f" omega_bar_11 = {r.omega_bar[0, 0]:.6g})",
            f"characteristic length b_c [m]: {r.characteristic_length:.6g}",
            f"output torque T4 [N m]: {r.output_torque:.6g}",
            f"single-pair damping ratio c/(2 sqrt(k m_ij)) (Sec. 4.1): {_fmt(r.zeta_single_pair)}",
            f"static mesh forces [N] (linear, in contact): {_fmt(r.static_mesh_force)}",
        ]
    if model.form == "topology":
        for sh in s["shafts"]:
            state = "fixed" if sh["fixed"] else f"J = {sh['inertia']:.6g} kg m^2"
            lines.append(f"shaft {sh['name']}: {state}, speed x{sh['speed_ratio']} of the reference driver, "
                         f"torque {sh['torque']:.6g} N m")
        lines += [
            "torques: " + ("balanced" if s["balanced"] else
                           f"not balanced (net power {s['net_power_per_unit_speed']:.6g} N m per unit speed: the "
                           "imbalance accelerates the train as a rigid body, which drops out of the coordinates)")
            + (f" by shaft {s['balance']}" if s["balance"] else ""),
            f"characteristic frequency omega_c [rad/s]: {s['characteristic_frequency']:.6g} "
            f"({s['characteristic_frequency_source']})",
            f"characteristic length b_c [m]: {s['characteristic_length']:.6g}; coupling twist scale [rad]: "
            f"{s['coupling_twist_scale']:.6g}",
        ]
        for e, k, c, f in zip(s["elements"], s["element_stiffness"], s["element_damping"], s["static_mesh_force"]):
            unit = ("N/m", "N s/m", "N") if e["kind"] == "mesh" else ("N m/rad", "N m s/rad", "N m")
            ratio = f", mesh frequency x{s['mesh_frequency_ratios'][e['name']]}" if e["kind"] == "mesh" else ""
            phase = s["mesh_phases"].get(e["name"], 0.0)
            ratio += f", phase {phase:.6g} mesh periods" if e["kind"] == "mesh" and phase else ""
            lines.append(f"{e['kind']} {e['name']}: k = {k:.6g} {unit[0]}, c = {c:.6g} {unit[1]}, static force "
                         f"{f:.6g} {unit[2]}{ratio}")
        for st in s.get("stages", []):
            sp_ = st["speeds"]
            per = ", ".join(f"{m} {v:.6g}" for m, v in st["mesh_frequency_per_speed"].items() if v is not None)
            lines += [
                f"planetary {st['name']}: sun {st['sun']}, ring {st['ring']}, carrier {st['carrier']}; teeth "
                f"{st['teeth']['sun']}/{st['teeth']['planet']}/{st['teeth']['ring']}, {st['planets']} planets at "
                f"{', '.join(f'{a:g}' for a in st['angles_deg'])} deg",
                f"  speeds (signed, x reference driver): sun {sp_['sun']:.6g}, ring {sp_['ring']:.6g}, carrier "
                f"{sp_['carrier']:.6g}; ratio with the ring held 1 + Z_r/Z_s = {st['ratio_fixed_ring']:.6g}",
                f"  mesh frequency Z_s |Omega_s - Omega_c| per unit shaft speed (mesh periods per revolution): {per}",
                f"  sun-ring phase {st['sun_ring_phase']:.6g}; load sharing of the sun meshes "
                + ", ".join(f"{x:.6g}" for x in st["load_sharing"] if x is not None),
            ]
        if "coordinate_elements" in s:
            lines.append("closed loops: coordinates are the deflections of " + ", ".join(s["coordinate_elements"])
                         + "; the other elements' deflections are combinations of them (element_map)")
    if model.parameters is not None:
        lines += [
            f"omega_ij^2 (Eq. 5a): {_fmt(s['omega_squared'])}",
            f"zeta_ij (Eq. 4j-m): {_fmt(s['zeta'])}",
            f"frequency ratio n: {s['frequency_ratio']}",
        ]
    lines.append(_bases_line(s))
    lines += [
        f"stiffness matrix W (q'' + D q' + W diag(kappa) g(q) = f): {_fmt(s['stiffness_matrix'])}",
        f"damping matrix D: {_fmt(s['damping_matrix'])}",
        f"mean forces f: {_fmt(s['force'])}",
        f"backlash b: {_fmt(s['backlash'])}",
        f"stiffness harmonics [cos, sin] per element: {s['stiffness_harmonics']}",
        f"natural frequencies omega_n (LTI, kappa = 1, in contact): {_fmt(s['natural_frequencies'])}",
    ]
    if "natural_frequencies_rad_s" in s:
        lines.append(f"natural frequencies [rad/s]: {_fmt(s['natural_frequencies_rad_s'])}")
    if "mode_types" in s and "planet" in s["mode_types"]:
        lines.append("mode types: " + ", ".join(f"{w:.6g} {t}" for w, t in zip(s["natural_frequencies"],
                                                                             s["mode_types"])))
    print("\n".join(lines))
    return 0
