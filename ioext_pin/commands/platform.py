"""``ioext platform [FILE] [--json]``: the platform summary (masses, inertia, rotors, tool tip)."""

from __future__ import annotations

import argparse

from ioext_pin.commands._args import add_platform_argument

NAME = "platform"
HELP = "print a platform's summary: mass, CoM, inertia, rotor table, tool tip"


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser)
    parser.add_argument("--json", action="store_true", help="print one JSON object")


def _mass_lines(values: dict, title: str) -> list[str]:
    """Mass, CoM and inertia about the CoM of one ``{mass_kg, com_m, inertia_kgm2}``."""
    return [*([title] if title else []),
            f"mass      {values['mass_kg']:.4f} kg",
            "com       [{:.4f}, {:.4f}, {:.4f}] m (body frame)".format(*values["com_m"]),
            "inertia   about the CoM, body axes (kg m^2):",
            *("          [{:9.6f} {:9.6f} {:9.6f}]".format(*row)
              for row in values["inertia_kgm2"])]


def format_summary(summary: dict) -> str:
    """Human-readable multi-line rendering of :meth:`Platform.summary`."""
    lines = [
        f"platform  {summary['name']}  ({summary['platform_file']})",
        f"urdf      {summary['urdf']}",
    ]
    locked = summary.get("locked_joints") or {}
    if locked:
        lines.append("locked    " + ", ".join(f"{name} = {value:g}" for name, value in
                                              locked.items()))
    bare = summary.get("without_added_parts")
    if bare:
        lines += _mass_lines(bare, f"without the added parts (URDF only, "
                                   f"{len(summary['added_parts'])} parts by placement):")
        lines += [f"          + {p['name']}: {p['mass_kg']:g} kg at "
                  + "[{:.3f}, {:.3f}, {:.3f}] m".format(*p["position_m"])
                  for p in summary["added_parts"]]
        lines.append("with the added parts:")
    lines += _mass_lines(summary, "")
    lines += [
        f"gravity   {summary['gravity_mps2']} m/s^2",
        "tool tip  " + ("none" if summary["tool_tip_m"] is None
                        else "[{:.3f}, {:.3f}, {:.3f}] m (body frame)".format(
                            *summary["tool_tip_m"])),
        f"outputs   auxiliary {', '.join(summary['auxiliary_outputs']) or 'none'} "
        f"(allocation {summary['allocation']}); legacy allocation rank "
        f"{summary['legacy_allocation_rank']}",
        "",
        f"{'rotor':<18} {'role':<9} {'position (m)':<26} "
        f"{'axis':<22} {'spin':<4} {'limits (N)':<14}",
    ]
    for r in summary["rotors"]:
        pos = "[{:6.3f} {:6.3f} {:6.3f}]".format(*r["position_m"])
        axis = "[{:5.2f} {:5.2f} {:5.2f}]".format(*r["axis"])
        lim = "[{:g}, {:g}]".format(*r["thrust_limits_N"])
        lines.append(f"{r['name']:<18} {r['role']:<9} {pos:<26} "
                     f"{axis:<22} {r['spin']:<4} {lim:<14}")
    return "\n".join(lines)


def run(args: argparse.Namespace) -> int:
    from ioext_pin.outputs import strict_json_dumps
    from ioext_pin.platforms.manipulator import is_manipulator, load_manipulator
    from ioext_pin.platforms.model import load_platform

    if is_manipulator(args.platform):
        summary = load_manipulator(args.platform).summary()
        text = format_summary(summary) + "\n" + format_joints(summary)
    else:
        summary = load_platform(args.platform).summary()
        text = format_summary(summary)
    print(strict_json_dumps(summary, indent=2) if args.json else text)
    return 0


def format_joints(summary: dict) -> str:
    """The arm of an aerial manipulator: one row per actuated joint, the body masses (names
    from the URDF escaped: :func:`~ioext_pin.escape.printable`)."""
    from ioext_pin.escape import printable

    lines = [(f"arm: end effector {printable(summary['end_effector'])}, flight controller "
              f"regulates the {summary['internal_velocity']} velocity (m_c, J_c above: the arm "
              "locked at home)"),
             (f"{'joint':<34} {'alias':<8} {'actuator':<8} {'limits':<18} {'effort':<7} "
              f"{'home':<7} bandwidth")]
    for j in summary["joints"]:
        lim = "[{:.4g}, {:.4g}]".format(*j["limits"])
        bw = "-" if j["bandwidth_radps"] is None else f"{j['bandwidth_radps']:g} rad/s"
        lines.append(f"{printable(j['name']):<34} {j['alias']:<8} {j['actuator']:<8} {lim:<18} "
                     f"{j['effort']:<7g} {j['home']:<7g} {bw}")
    lines.append("body masses by joint (kg): " + ", ".join(f"{printable(k)} {v:.4g}" for k, v in
                                                         summary["link_masses_kg"].items()))
    return "\n".join(lines)
