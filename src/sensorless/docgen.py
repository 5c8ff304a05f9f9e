"""Generate docs/scenario-reference.md from the scenario's dataclasses.

    python -m sensorless.docgen                  # rewrite docs/scenario-reference.md
    python -m sensorless.docgen --check          # exit 1 if the committed file is stale
    python -m sensorless.docgen --out FILE       # write elsewhere ('-' for stdout)

Written generically: it walks `dataclasses.fields` of `config.Scenario` recursively (a
section per nested dataclass, whatever the classes are called), takes each section's
explanation from its class docstring, a field's unit, range and meaning from the field's
`metadata` ("unit", "range", "doc") where the config classes give them and otherwise from
the table `LEAF_FACTS` by the field's own name, and the allowed values of every `kind`
(and of `robot`) from the package's plug-in registries (a module's REGISTRY).
"""

from __future__ import annotations

import argparse
import dataclasses
import importlib
import inspect
import sys
from pathlib import Path

from .kinds import CONFIGS, KindConfig
from .config import Scenario

# Unit and allowed range by a field's own (leaf) name, or by its last dotted parts where the
# leaf name alone is ambiguous ("contact.model"), used where the field has no metadata.
# "per joint" / "per parameter": a list with one value per joint / model parameter.
LEAF_FACTS = {
    # the drives: the model's ([robot] of kind urdf / mjcf) and the plant's unmodelled ones
    "unmodelled.armature": ("kg m^2, one or per joint", ">= 0 (added to H's diagonal)"),
    "unmodelled.damping": ("N m s/rad, one or per joint", ">= 0"),
    "unmodelled.coulomb": ("N m, one or per joint", ">= 0 (added to plant.joint_coulomb)"),
    "robot.armature": ("kg m^2, one or per joint", ">= 0; unset: the file's (declared: one "
                                                   "regressor column per joint)"),
    "robot.damping": ("N m s/rad, one or per joint", ">= 0 (viscous); unset: the file's"),
    "robot.coulomb": ("N m, one or per joint", ">= 0; unset: the file's (declared: one "
                                               "regressor column per joint, f tanh(qd / v_s))"),
    "robot.coulomb_speed": ("rad/s", "> 0: v_s of the model's Coulomb friction"),
    "robot.mjcf": ("—", "a path to an MJCF (.xml) file"),
    "task.yaw_deg": ("deg", "-360 to 360: the tool's turn about the surface normal"),
    "torque_limit": ("N m per joint", "\"robot\" (the file's effort / actuator limits), "
                                      "\"none\", or numbers >= 0 (0 = unlimited)"),
    # the holding brakes (module brakes), engaged on the supervisor's command
    "plant.brakes.torque": ("N m per joint", "\"auto\" (the supervisor's torque limits) or "
                                             "numbers >= 0"),
    "plant.brakes.engage_delay": ("s", "0 to 10: from the command to the brakes holding"),
    # the safety supervisor (module supervisor) and its safe action (module safe_actions)
    "supervisor.enabled": ("—", "\"live\" (default: on in a RealtimeController, off in "
                                "simulate and sweeps), true or false"),
    "supervisor.force_limit": ("N", "> 0 or \"inf\" (off); |lam_hat|; at least the force profile"),
    "supervisor.force_error": ("N", "> 0 or \"inf\"; |lam_hat - lam_des| while pressing"),
    "supervisor.torque_limit": ("N m per joint", "\"robot\" (the robot's own, else 3 x the "
                                                 "task's; at most the drives'), or numbers > 0"),
    "supervisor.torque_rate": ("N m/s", "> 0 or \"inf\""),
    "supervisor.joint_speed": ("rad/s", "> 0 or \"inf\"; |qd_hat|"),
    "supervisor.tracking_error": ("rad", "> 0 or \"inf\"; |y - q_des|"),
    "supervisor.constraint_residual": ("m", "> 0 or \"inf\"; |phi(FK(y))| while pressing"),
    "supervisor.contact_loss": ("m/s^2", "\"auto\", > 0 or \"inf\"; RMS normal acceleration"),
    "supervisor.window": ("samples", "1 to 10000 (the contact-loss indicator's window)"),
    "supervisor.innovation": ("rad", "> 0 or \"inf\"; one-step prediction error of y"),
    "supervisor.frozen_angle": ("rad", "\"auto\", > 0 or \"inf\""),
    "action.kind": ("—", "\"hold\", \"float\" or \"retract\""),
    "action.damping": ("N m s/rad, one or per joint", ">= 0; unset: from the model's inertia"),
    "action.stiffness": ("N m/rad, one or per joint", ">= 0; unset: from the model's inertia"),
    "action.distance": ("m", "0 to 1 (how far the tool retracts)"),
    "action.speed": ("m/s", "1e-6 to 10"),
    # the faults injected (module faults)
    "faults.surface_vanishes": ("s", "\"never\" or a time (compliant contact or MuJoCo)"),
    "faults.push_time": ("s", "\"never\" or a time"),
    "faults.push_duration": ("s", ">= 0"),
    "faults.push_force": ("N", "0 to 1e6"),
    "faults.push_direction": ("—", "(x, y) or (x, y, z), not zero; unset: into the surface"),
    "faults.glitch_time": ("s", "\"never\" or a time"),
    "faults.glitch_joint": ("—", "a joint, 1-based"),
    "faults.glitch_offset": ("rad", "-10 to 10"),
    "faults.freeze_time": ("s", "\"never\" or a time (the encoders repeat their sample)"),
    "name": ("—", "a folder name (no '/', not empty)"),
    "description": ("—", "free text"),
    "robot": ("—", "a registered robot"),
    "duration": ("s", "> 0"),
    "control_period": ("s", "> 0, at most duration"),
    "angle_deg": ("deg", "0 < angle < 180"),
    "surface.point": ("m", "three numbers (x, y, z) from -100 to 100"),
    "surface.normal": ("—", "three numbers, not all zero (normalised)"),
    "surface.centre": ("m", "three numbers (x, y, z) from -100 to 100"),
    "surface.radius": ("m", "> 0, at most 100"),
    "surface.side": ("—", "'outside' or 'inside' (where the tool is)"),
    "surface.direction": ("—", "three numbers, not all zero (normalised)"),
    "surface.normal1": ("—", "three numbers, not all zero (normalised); groove: a plane's normal"),
    "surface.normal2": ("—", "three numbers, more than 5.7 deg from normal1 (normalised)"),
    "force.scale": ("—", "one number per constraint, -1000 to 1000 (lam_des of constraint r = "
                         "scale[r] x the profile); unset: 1 each"),
    "task": ("—", "a [task] table for a spatial (urdf) robot: its kinds' tables below; "
                 "docs/spatial.md"),
    "offset": ("m", "any"),
    "s_start": ("m", "the path must stay reachable"),
    "length": ("m", "the path must stay reachable"),
    "phi_tool_deg": ("deg", "any"),
    "elbow": ("—", "'up' or 'down'"),
    "force.base": ("N", "any"),
    "force.rise": ("N", "any"),
    # [robot] of kind "planar" (robots/planar.py) and "urdf" (robots/urdf.py)
    "robot.lengths": ("m per link", "2 to 8 numbers > 0 (n = their count)"),
    "robot.masses": ("kg per link", "n numbers > 0"),
    "robot.com": ("m per link", "n pairs [along, across] in the link frame"),
    "robot.inertias": ("kg m^2 per link", "n numbers > 0, about the centre of mass"),
    "robot.q_min_deg": ("deg per joint", "n numbers"),
    "robot.q_max_deg": ("deg per joint", "n numbers, each > q_min_deg's"),
    "robot.base": ("m", "two numbers (x, y): joint 1's position"),
    "robot.g0": ("m/s^2", ">= 0 (along -y)"),
    "robot.urdf": ("—", "a path to a .urdf file or 'example-robot-data/NAME'"),
    "robot.tool_frame": ("—", "a frame of the URDF"),
    "robot.tool_offset": ("m", "three numbers: the tool point in the (turned) tool frame"),
    "robot.tool_rotation_deg": ("deg", "three numbers in [-360, 360]: the tool frame turned "
                                       "by R_x R_y R_z about its own axes; its z is the "
                                       "approach axis"),
    "robot.joints": ("—", "the actuated joints in chain order (revolute or prismatic; unset: "
                          "every movable joint not locked)"),
    "robot.locked": ("rad or m", "a table { joint_name = value }; joints in neither list "
                                     "are locked at 0"),
    "robot.friction": ("N m s/rad per joint", "n numbers >= 0 (viscous; urdf: unset = the "
                                              "URDF's damping)"),
    # [task] kinds (tasks_spatial.py)
    "task.orientation": ("—", "'held' (the start's) or 'normal' (to the surface)"),
    "task.q_start_deg": ("deg per joint", "n numbers: inverse kinematics' first guess "
                                          "(unset: the joint-range centres)"),
    "task.start": ("m", "three numbers (x, y, z), projected on the surface"),
    "task.end": ("m", "three numbers (x, y, z), projected on the surface"),
    "task.centre": ("m", "three numbers (x, y, z), projected on the plane"),
    "task.radius": ("m", "> 0, at most 100"),
    "task.turns": ("turns", "-1000 to 1000"),
    "task.start_angle_deg": ("deg", "any"),
    "task.rise": ("m", "-100 to 100: along the axis over the helix"),
    "rise_time": ("s", "> 0"),
    "amplitude": ("N", "any"),
    "period": ("s", "> 0"),
    "t_switch": ("s", ">= 0"),
    "final": ("N", "any"),
    "force.value": ("N", "from -1e6 to 1e6"),
    "substeps": ("—", "integer >= 1"),
    "engine": ("—", "'builtin' (the compiled plant) or 'mujoco'"),
    "integrator": ("—", "a MuJoCo integrator name (mujoco_plant.INTEGRATORS)"),
    "solref": ("(s, —)", "two numbers > 0: time constant, damping ratio"),
    "solimp": ("(—, —, m, —, —)", "five numbers: 0 < d0, d_width < 1, width > 0, midpoint, power"),
    "tool_radius": ("m", "> 0"),
    "baumgarte": ("1/s", ">= 0"),
    "time": ("s", "< 0: never; else within the run"),
    "odd_factor": ("—", "> 0"),
    "even_factor": ("—", "> 0"),
    "contact.model": ("—", "`rigid` or `compliant`"),
    "observer.model": ("—", "`true` (follows the plant), `nominal`, `adaptive` (the controller's p_hat) "
                            "or `identified` (nominal + online identification, gpi and momentum)"),
    "stiffness": ("N/m", "> 0"),
    "damping": ("N s/m", ">= 0"),
    "friction_coefficient": ("—", ">= 0"),
    "viscous_friction": ("N s/m", ">= 0"),
    "friction_velocity": ("m/s", "> 0"),
    "start_gap": ("m", "0 to 1; > 0 needs model compliant and an arm in 3-D"),
    "joint_coulomb": ("N m per joint", ">= 0"),
    "joint_friction_speed": ("rad/s", "> 0"),
    "max_joint_speed": ("rad/s", "> 0"),
    "max_force": ("N", "> 0"),
    "counts_per_rev": ("counts per joint", "0 (off) or >= 1"),
    "noise_std_deg": ("deg per joint", ">= 0 (0 = off)"),
    "delay_periods": ("control periods", "integer 0 to 1000"),
    "seed": ("—", "integer >= 0"),
    "torque_step": ("N m per joint", ">= 0 (0 = off)"),
    "relative": ("—", "0 <= relative < 1"),
    "order": ("—", "integer 1 to 4 (GPI)"),
    "omega0": ("rad/s", "> 0; forward Euler needs omega0 T below about 0.1; omitted: 0.1 / T, 0.05 / T with noisy or quantised encoders (docs/spatial.md)"),
    "poles": ("1/s", "order + 2 values with negative real part, discrete spectral radius < 1"),
    "gains": ("—", "order + 2 values lam_0 .. lam_(k+1), Hurwitz"),
    "cutoff": ("rad/s", "> 0"),
    "momentum_gain": ("1/s", "> 0"),
    "epsilon": ("s", "> T/2 for the default coefficients"),
    "high_gain_coefficients": ("—", "2 positive values (a1, a2)"),
    "K_d": ("N m s/rad per joint (one number, a list, or an n x n matrix)", "> 0 (symmetric positive-definite); omitted: designed from H(q_0) (docs/spatial.md)"),
    "L": ("1/s per joint (one number or a list)", "> 0; omitted: 0.02 / T"),
    "eta": ("rad/(N s^2)", ">= 0"),
    "mu": ("1/s", ">= 0"),
    "Gamma_inv": ("per parameter (one number or a list)", ">= 0 (0 switches adaptation off); omitted: designed per regressor column"),
    "force_kp": ("—", ">= 0"),
    "switching_gain": ("N m per joint", ">= 0"),
    "boundary_layer": ("rad/s", "> 0"),
}

OUT = Path("docs") / "scenario-reference.md"  # relative to the repository root (run it there)


def _nested(f):
    """The dataclass a field holds (through its default factory), or None for a leaf."""
    factory = f.default_factory
    if factory is not dataclasses.MISSING and dataclasses.is_dataclass(factory):
        return factory
    return None


def _default(f):
    if f.default is not dataclasses.MISSING:
        return f.default
    if f.default_factory is not dataclasses.MISSING:
        return f.default_factory()
    return None


def _format(value) -> str:
    if value is None:
        return "(none)"
    if isinstance(value, str):
        return f'`"{value}"`' if value else '`""`'
    if isinstance(value, tuple):
        if len(value) > 4 and len(set(value)) < len(value):  # e.g. Gamma_inv: runs of values
            runs, last, count = [], object(), 0
            for v in value + (object(),):
                if v == last:
                    count += 1
                    continue
                if count:
                    runs.append(f"{last:g} ×{count}" if count > 1 else f"{last:g}")
                last, count = v, 1
            return "`[" + ", ".join(runs) + "]`"
        return "`[" + ", ".join(f"{v:g}" for v in value) + "]`"
    if isinstance(value, float):
        return f"`{value:g}`"
    return f"`{value}`"


def registries() -> dict:
    """Plug-in registries of the package: {'observer': [...], 'controller': [...], ...},
    found as REGISTRY in sensorless.<name>s or sensorless.<name> for each section name."""
    found = {}
    names = {f.name for f in dataclasses.fields(Scenario)}
    for name in names:
        for module_name in (f"sensorless.{name}s", f"sensorless.{name}"):
            try:
                module = importlib.import_module(module_name)
            except ImportError:
                continue
            registry = getattr(module, "REGISTRY", None)
            if isinstance(registry, dict):
                found[name] = list(registry)
                break
    return found


def _facts(f, section):
    """(unit, allowed) of a leaf field in `section`."""
    unit, allowed = f.metadata.get("unit"), f.metadata.get("range")
    dotted = f"{section}.{f.name}" if section else f.name
    fallback = next((facts for key, facts in LEAF_FACTS.items()
                     if dotted == key or dotted.endswith("." + key)), ("", ""))
    unit = unit or fallback[0] or "?"
    allowed = allowed or fallback[1] or "?"
    kinds = registries()
    # A kind section nested in a section ([supervisor.action]) is registered under its
    # full path; a top-level one under its first name.
    key = (section if section in CONFIGS else section.split(".")[0]) if section else f.name
    if not section and f.name in kinds:
        allowed = ", ".join(f"`{k}`" for k in kinds[key])
        unit = "—"
    elif f.name == "kind":
        # A kind's own table: its value selects the table; the section's other kinds
        # have theirs.
        others = [k for k in CONFIGS.get(key, {}) if k != _default(f)]
        allowed = _format(_default(f)) + (
            " (this table; other kinds: " + ", ".join(f"`{k}`" for k in others) + ")"
            if others else " (the only kind)")
        unit = "—"
    return unit, allowed


def _doc(cls) -> str:
    doc = inspect.getdoc(cls) or ""
    return " ".join(doc.split())


def sections(cls=Scenario, prefix=""):
    """(section path, class, [fields that are leaves]) for cls and every nested dataclass."""
    leaves, nested = [], []
    for f in dataclasses.fields(cls):
        if f.name.startswith("_"):
            continue
        sub = _nested(f)
        (nested if sub is not None else leaves).append((f, sub))
    yield prefix.rstrip("."), cls, [f for f, _ in leaves]
    for f, _ in leaves:  # a name or a table of some kind (robot, task): each kind's table
        if not prefix and f.name in CONFIGS and f.name != "kind":
            for kind_cls in CONFIGS[f.name].values():
                yield from sections(kind_cls, f"{f.name}.")
    for f, sub in nested:
        if issubclass(sub, KindConfig):  # a section with kinds: each kind's own class
            for kind_cls in CONFIGS.get(sub.SECTION, {}).values():
                yield from sections(kind_cls, f"{prefix}{f.name}.")
        else:
            yield from sections(sub, f"{prefix}{f.name}.")


def markdown() -> str:
    lines = ["# Scenario reference", "",
             "<!-- generated by `python -m sensorless.docgen` from the config dataclasses; "
             "do not edit by hand -->", "",
             "Every setting of a scenario file (TOML, or YAML with PyYAML) and of "
             "`sensorless run SCENARIO --set KEY=VALUE`. A file need only give what differs "
             "from the defaults below; `scenario.toml` in every output folder is the fully "
             "resolved scenario. Units are SI with angles in radians unless a name ends in "
             "`_deg`. Lists marked *per joint* take one value per joint (3 for the A465). "
             "Ranges are what the loader accepts; a value outside one is refused with a "
             "one-line message naming the key.", ""]
    for path, cls, fields in sections():
        title = f"`[{path}]`" if path else "Top level"
        kind = next((k for k, c in CONFIGS.get(path, {}).items() if c is cls), None)
        if kind is not None:
            title += f" with kind = {_format(kind)}"
        lines += [f"## {title}", ""]
        doc = _doc(cls)
        if doc:
            lines += [doc, ""]
        if not fields:
            continue
        lines += ["| key | default | unit | allowed |", "|---|---|---|---|"]
        if kind is not None and "kind" not in {f.name for f in fields}:  # a table's selector
            others = ", ".join(f"`{k}`" for k in CONFIGS[path] if k != kind)
            lines.append(f"| `{path}.kind` | (required) | — | {_format(kind)} (this table; "
                         f"other kinds: {others}) |")
        for f in fields:
            unit, allowed = _facts(f, path)
            key = f"{path}.{f.name}" if path else f.name
            required = f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
            default = "(required)" if required else _format(_default(f))
            lines.append(f"| `{key}` | {default} | {unit} | {allowed} |")
        lines.append("")
    return "\n".join(lines).rstrip() + "\n"


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(prog="python -m sensorless.docgen",
                                     description="Generate docs/scenario-reference.md.")
    parser.add_argument("--out", default=str(OUT), help="output file ('-': stdout)")
    parser.add_argument("--check", action="store_true",
                        help="exit 1 if the file differs from what would be generated")
    args = parser.parse_args(argv)
    text = markdown()
    if args.out == "-":
        sys.stdout.write(text)
        return 0
    path = Path(args.out)
    if args.check:
        current = path.read_text(encoding="utf-8") if path.exists() else ""
        if current != text:
            print(f"{path} is stale: run 'python -m sensorless.docgen'", file=sys.stderr)
            return 1
        return 0
    path.write_text(text, encoding="utf-8")
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
