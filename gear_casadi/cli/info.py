"""``gear-casadi info MODEL``: the Eq. (4)-(5) reduction of a model."""

from __future__ import annotations

import numpy as np

from ._common import add_model_argument, print_json, read_model


def register(sub) -> None:
    p = sub.add_parser("info", help="print the dimensionless parameters and natural frequencies of a model")
    add_model_argument(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(run=run)


def model_summary(model) -> dict:
    """Everything ``info`` reports, as a JSON-ready dictionary."""
    prm = model.parameters
    out = {"name": model.name, "form": model.form, "source": model.source}
    out.update(prm.as_dict())
    out["natural_frequencies"] = prm.natural_frequencies.tolist()
    red = model.reduction
    if red is not None:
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
    return out


def _fmt(a) -> str:
    return np.array2string(np.asarray(a), precision=6, separator=", ", suppress_small=False)


def run(args) -> int:
    model = read_model(args)
    s = model_summary(model)
    if args.json:
        print_json(s)
        return 0
    lines = [f"model: {s['name']} ({s['form']}, {s['source']})"]
    if model.reduction is not None:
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
    lines += [
        f"omega_ij^2 (Eq. 5a): {_fmt(s['omega_squared'])}",
        f"zeta_ij (Eq. 4j-m): {_fmt(s['zeta'])}",
        f"mean forces f1, f2 (Eq. 5c,d): {_fmt(s['force'])}",
        f"backlash b1, b2: {_fmt(s['backlash'])}",
        f"stiffness harmonics [cos, sin] per mesh: {s['stiffness_harmonics']}",
        f"frequency ratio n: {s['frequency_ratio']}",
        f"natural frequencies omega_n (LTI, kappa = 1, in contact): {_fmt(s['natural_frequencies'])}",
    ]
    if model.reduction is not None:
        lines.append(f"natural frequencies [rad/s]: {_fmt(s['natural_frequencies_rad_s'])}")
    print("\n".join(lines))
    return 0
