"""``ioext check [PLATFORM] [--envelope FILE] [--aux KIND] [--no-prove] [--budget S]
[--samples N] [--seed S] [--internal FILE] [--json]``.

Checks Theorem 1's conditions for the Quad-IO problem of a platform over an operating envelope:
relative degrees, the Condition 1 table (exact: symbolic zeros), Γ and the internal A evaluated
exactly at the hover trim and at the envelope's ``operating_points``, a proof of Condition 2 over
the whole envelope (interval branch and bound, :mod:`ioext_pin.engine.certify`; ``--budget``
CPU seconds per matrix, default :data:`~ioext_pin.limits.PROOF_SECONDS`; kept in
the proof cache, :mod:`ioext_pin.engine.proof_cache`): proven / violated (with the state) /
undecided (open volume, smallest bound), and Condition 2 statistics over ``--samples`` states.
``--no-prove`` skips the proof (a fast look): the samples can then show a violation, never that
Condition 2 holds, so a sampled check without failure is ``undecided``. ``--prove`` (the former
opt-in) is accepted and changes nothing. Then feasibility: the hover trim of every rotor and the
thrust range each rotor must cover over the envelope (the collective thrust ``f3`` through the
legacy mixer at zero torque, the auxiliary thrusts directly) against its range
``[thrust_min, thrust_max]`` (both limits); for an aerial manipulator also the torque each
joint (torque-actuated or servo) gives at hover with the arm at home against its effort
(:mod:`ioext_pin.platforms.joint_torques`).

Two verdict lines, Theorem 1's and feasibility's; JSON ``verdict`` is Theorem 1's (``proven``,
``violated``, ``undecided``; ``method`` says ``proof`` or ``samples``, ``cached`` whether the
proof was read from the cache), ``feasibility.status`` is ``feasible`` / ``infeasible``. Exit
code 0 when Theorem 1 is proven and the platform is feasible; 1 when Theorem 1 is violated or
undecided (a sampled check among them), or a rotor's range (or a joint's effort) cannot hold
the demand (or the problem is structurally defective); 2 for bad input. ``--internal FILE``
(an identified internal-controller model) adds its comparison with the platform's model and
the outer loop's hover poles and steady-state error when it flies (``internal_controller`` in
the JSON; not part of the verdict). ``--internal px4``
(or a PX4 ``FILE.ulg``) checks the vehicle with PX4's controller inside instead
(:mod:`ioext_pin.px4.composite`: the setpoints dynamically extended; ``px4`` in the JSON).
"""

from __future__ import annotations

import argparse
from typing import TYPE_CHECKING

from ioext_pin.commands._args import (
    add_aux_argument,
    add_platform_argument,
    non_negative_int,
    positive_float,
    positive_int,
)
from ioext_pin.errors import EXIT_NEGATIVE
from ioext_pin.limits import PROOF_SECONDS

if TYPE_CHECKING:
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.platforms.joint_torques import JointTorque
    from ioext_pin.platforms.manipulator_problem import ManipulatorProblem
    from ioext_pin.platforms.model import ThrustDemand, TrimThrust
    from ioext_pin.platforms.quadrotor import QuadrotorProblem
    from ioext_pin.px4.composite import Px4CompositeProblem

NAME = "check"
HELP = "check Theorem 1's conditions (relative degree, Condition 1 and 2) over an envelope"



def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_platform_argument(parser)
    parser.add_argument("--envelope", default=None, metavar="FILE",
                        help="operating envelope TOML "
                             "(default: ioext_pin/data/quad_io_envelope.toml)")
    add_aux_argument(parser)
    proof = parser.add_mutually_exclusive_group()
    proof.add_argument("--no-prove", dest="prove", action="store_false",
                       help="skip the proof of Condition 2 (a fast look on the samples: it can "
                            "show a violation, never a proof; no failure is 'undecided', exit 1)")
    proof.add_argument("--prove", dest="prove", action="store_true",
                       help="the default (kept for scripts): prove Condition 2 over the whole "
                            "envelope: proven / violated with the state / undecided")
    parser.set_defaults(prove=True)
    parser.add_argument("--budget", type=positive_float, default=PROOF_SECONDS,
                        metavar="SECONDS",
                        help=f"CPU-time budget of the proof per matrix (default "
                             f"{PROOF_SECONDS:g} s); when it runs out the verdict is "
                             "undecided")
    parser.add_argument("--samples", type=positive_int, default=2000,
                        help="number of uniform envelope samples (default 2000)")
    parser.add_argument("--seed", type=non_negative_int, default=0,
                        help="sampling seed (default 0)")
    parser.add_argument("--internal", default=None, metavar="FILE",
                        help="an identified internal-controller model (ioext identify's "
                             "internal_controller.toml): compare it with the platform's model "
                             "and evaluate the outer loop flying it at hover; 'px4' (PX4 "
                             "v1.15.2's defaults) or a PX4 ULog (FILE.ulg: the parameters it "
                             "stored): check the vehicle with PX4's controller inside")
    parser.add_argument("--json", action="store_true", help="print one JSON object")


#: Float64 values held per envelope sample (state, Γ, its singular values, Condition 1 terms).
_VALUES_PER_SAMPLE = 128
#: Cost of one sample (s; 2000 samples take ~0.1 s with margin).
_SECONDS_PER_SAMPLE = 1.0e-4


def run(args: argparse.Namespace) -> int:
    from ioext_pin.engine.envelope import Envelope
    from ioext_pin.engine.proof import ProofBudget
    from ioext_pin.engine.theorem import check
    from ioext_pin.limits import estimate_memory, refuse_if_too_large
    from ioext_pin.outputs import strict_json_dumps
    from ioext_pin.platforms.joint_torques import hover_joint_torques
    from ioext_pin.platforms.manipulator_problem import ManipulatorProblem, load_any_problem

    refuse_if_too_large(f"check --samples {args.samples}",
                        estimate_memory((args.samples, _VALUES_PER_SAMPLE)),
                        args.samples * _SECONDS_PER_SAMPLE, hint="lower --samples")
    px4 = (px4_composite(args.platform, args.internal, args.aux) if is_px4(args.internal)
           else None)
    problem = px4 if px4 is not None else load_any_problem(args.platform, aux=args.aux)
    envelope = Envelope.load(args.envelope) if args.envelope else problem.default_envelope
    budget = ProofBudget(seconds=args.budget)
    report = check(problem, envelope, samples=args.samples, seed=args.seed, prove=args.prove,
                   budget=budget)
    assert envelope is not None  # check() raised a ConfigError otherwise
    trim = problem.platform.hover_trim()
    demand = envelope_thrust_demand(problem, envelope)
    joints = (hover_joint_torques(problem.manipulator)
              if isinstance(problem, ManipulatorProblem) else ())
    problems = feasibility_problems(trim, demand) + joint_problems(joints)
    internal = (px4_report(px4, envelope, args.samples, args.seed) if px4 is not None
                else internal_report(args.platform, args.internal) if args.internal else None)
    arm = ", hover joint torques within their efforts" if joints else ""
    feasible_line = ("feasibility: feasible (hover trim and envelope demand inside every "
                     f"rotor's range{arm})" if not problems else
                     "feasibility: infeasible (" + "; ".join(problems) + ")")
    if args.json:
        data = report.to_dict()
        data["platform"] = args.platform or "bundled quad_io"
        data["aux"] = args.aux
        data["hover_trim"] = {"within_limits": all(t.within_limits for t in trim + joints),
                              "rotors": [t.to_dict() for t in trim]}
        if joints:
            data["hover_trim"]["joints"] = [j.to_dict() for j in joints]
        data["envelope_thrust"] = {"within_limits": all(d.within_limits for d in demand),
                                   "rotors": [d.to_dict() for d in demand]}
        data["feasibility"] = {"status": "infeasible" if problems else "feasible",
                               "problems": problems}
        if internal is not None:
            data["px4" if px4 is not None else "internal_controller"] = internal
        print(strict_json_dumps(data, indent=2))
    else:
        lines = report.summary_text().splitlines()
        lines[-1:-1] = [format_trim(trim), format_demand(demand)] + (
            [format_joint_torques(joints)] if joints else []) + (
            [str(internal["line"])] if internal is not None else [])
        lines.append(feasible_line)
        print("\n".join(lines))
    return 0 if report.holds and not problems else EXIT_NEGATIVE


def feasibility_problems(trim: tuple[TrimThrust, ...],
                         demand: tuple[ThrustDemand, ...]) -> list[str]:
    """One phrase per rotor whose hover trim or envelope demand leaves its thrust range (N),
    below ``thrust_min`` or above ``thrust_max``."""
    out = []
    for t in trim:
        if t.thrust < t.thrust_min:
            out.append(f"rotor {t.name}: hover trim {t.thrust:.4g} N below its minimum "
                       f"{t.thrust_min:g} N")
        elif t.thrust > t.thrust_max:
            out.append(f"rotor {t.name}: hover trim {t.thrust:.4g} N above its maximum "
                       f"{t.thrust_max:g} N")
    for d in demand:
        if d.low < d.thrust_min:
            out.append(f"rotor {d.name}: the envelope needs {d.low:.4g} N, below its minimum "
                       f"{d.thrust_min:g} N")
        if d.high > d.thrust_max:
            out.append(f"rotor {d.name}: the envelope needs {d.high:.4g} N, above its maximum "
                       f"{d.thrust_max:g} N")
    return out


def joint_problems(joints: tuple[JointTorque, ...]) -> list[str]:
    """One phrase per joint whose hover torque exceeds its effort."""
    return [f"joint {j.name}: hover torque {j.torque:.4g} {j.unit} beyond its effort "
            f"{j.effort:g} {j.unit}" for j in joints if not j.within_limits]


def format_joint_torques(joints: tuple[JointTorque, ...]) -> str:
    """One line: every joint's hover torque against its effort."""
    cells = ", ".join(f"{j.name} {j.torque:.3g} of {j.effort:g} {j.unit}"
                      f"{'' if j.within_limits else ' (OUTSIDE)'}" for j in joints)
    ok = all(j.within_limits for j in joints)
    return (f"Hover joint torques (arm at home): {cells} -> "
            f"{'within' if ok else 'OUTSIDE'} the efforts")


def is_px4(internal: str | None) -> bool:
    """``--internal px4`` or ``--internal FILE.ulg``: PX4's controller inside the vehicle."""
    return internal is not None and (internal == "px4" or internal.lower().endswith(".ulg"))


def px4_composite(platform: str | None, internal: str, aux: str) -> Px4CompositeProblem:
    """The vehicle with PX4 inside (:mod:`ioext_pin.px4.composite`): PX4 v1.15.2's defaults
    for ``px4``, the parameters a ULog stored at boot for ``FILE.ulg``; a rigid platform, the
    auxiliary actuation the composite's own (``--aux`` left at its default)."""
    from ioext_pin.errors import ConfigError
    from ioext_pin.platforms.manipulator import is_manipulator
    from ioext_pin.platforms.model import load_platform
    from ioext_pin.px4.composite import build_composite

    if aux != "double_integrator":
        raise ConfigError(f"--aux {aux} does not apply with --internal {internal}: the PX4 "
                          "composite puts three integrators on each auxiliary thrust")
    if is_manipulator(platform):
        raise ConfigError(f"--internal {internal} takes rigid platforms only: {platform} "
                          "declares [[joints]]")

    params = None
    if internal != "px4":
        from ioext_pin.flightlog.px4_log import px4_parameters_from_ulog

        params = px4_parameters_from_ulog(internal).parameters
    return build_composite(load_platform(platform), params)


def px4_report(problem: Px4CompositeProblem, envelope: Envelope, samples: int,
               seed: int) -> dict[str, object]:
    """What the check of the PX4 composite means (JSON ``px4``, a ``line`` for the text): the
    release, the parameters changed, the inputs PX4 reads, and the share of the envelope's
    samples at which PX4's limits (left out of the model) are all inactive."""
    from ioext_pin.px4 import PX4_COMMIT, PX4_RELEASE

    X = envelope.sample(problem, samples, seed)
    inside = float(problem.limits_inactive(X).mean())
    changed = problem.params.changed()
    line = (f"PX4 {PX4_RELEASE} inside ({len(changed)} parameters changed from its defaults"
            f"{': ' + ', '.join(f'{k} {v:g}' for k, v in changed.items()) if changed else ''}); "
            "u1 are the rates of its acceleration and yaw-rate setpoints (the setpoints are "
            "states: PX4 reads velocity, acceleration feed-forward, yaw, yaw rate from them); "
            "internal A = I (PX4 inverts nothing); continuous-time model, saturations off: "
            f"PX4's limits are all inactive at {100 * inside:.1f} % of the samples (the "
            "verdict covers the rest as a statement about the model)")
    return {"release": PX4_RELEASE, "commit": PX4_COMMIT, "parameters_changed": changed,
            "motor_time_constant": problem.motor_time_constant,
            "aux_integrators": problem.aux_order,
            "setpoint_inputs": list(problem.input_names[:4]),
            "limits_inactive_fraction": inside, "line": line}


def internal_report(platform: str | None, path: str) -> dict[str, object]:
    """``--internal FILE``: the identified internal controller against the platform's model and
    its effect on the outer loop at hover (:mod:`ioext_pin.linear.internal_knowledge`); JSON
    ``internal_controller`` with a ``line`` for the text output."""
    import numpy as np

    from ioext_pin.linear.internal_knowledge import linearized
    from ioext_pin.sim.internal import internal_spec_from
    from ioext_pin.studies.setup import load_setup

    spec = internal_spec_from(path)
    assert spec.mass is not None and spec.inertia is not None  # a model file gives both
    scenario = load_setup("scenario1", [f"platform={platform}"] if platform else [])
    model = scenario.platform
    dm = spec.mass / float(model.mass) - 1.0
    dJ = np.linalg.norm(np.array(spec.inertia) - model.inertia, 2) / np.linalg.norm(
        model.inertia, 2)
    lin = linearized(scenario, spec)
    line = (f"internal controller {path}: m_c {spec.mass:.4g} kg ({100 * dm:+.2f} % of the "
            f"model's), J_c off by {100 * dJ:.2f} % (spectral norm); the outer loop flying it: "
            f"max Re {lin['max_real_part']:.4g} 1/s at hover, steady-state vz error "
            f"{lin['steady_state_error']['vz']:+.4g} m/s (the outer loop relies on m_c; J_c only "
            f"changes the response to torque noise, the gains nothing: build it for this "
            f"controller with ioext export --internal FILE)")
    return {"file": path, "mass": spec.mass, "inertia": [list(r) for r in spec.inertia],
            "mass_relative_difference": dm, "inertia_relative_difference": float(dJ),
            "hover": lin, "line": line}


def envelope_thrust_demand(
        problem: QuadrotorProblem | ManipulatorProblem | Px4CompositeProblem,
        envelope: Envelope) -> tuple[ThrustDemand, ...]:
    """Per rotor, the thrust range the envelope asks for (collective thrust ``f3`` through the
    legacy mixer at zero torque; each auxiliary thrust state ``f1, f2, f4, ...`` directly)."""
    lo, hi = envelope.bounds(problem)
    names = problem.state_names
    f3 = (float(lo[names.index("f3")]), float(hi[names.index("f3")]))
    aux = tuple((float(lo[names.index(c)]), float(hi[names.index(c)])) if c in names else (0.0, 0.0)
                for c in problem.aux_channel_names)
    return problem.platform.thrust_demand(f3, aux)


def format_demand(demand: tuple[ThrustDemand, ...]) -> str:
    """One line: every rotor's thrust range over the envelope (N) against its own range."""
    cells = ", ".join(f"{d.name} {d.low:.3g}..{d.high:.3g}{'' if d.within_limits else ' (OUTSIDE)'}"
                      for d in demand)
    ok = all(d.within_limits for d in demand)
    return f"Envelope thrust (N): {cells} -> {'within' if ok else 'OUTSIDE'} the thrust ranges"


def format_trim(trim: tuple[TrimThrust, ...]) -> str:
    """One line: every rotor's hover thrust (N) and whether it is inside its range."""
    cells = ", ".join(f"{t.name} {t.thrust:.3g}{'' if t.within_limits else ' (OUTSIDE)'}"
                      for t in trim)
    ok = all(t.within_limits for t in trim)
    return f"Hover trim (N): {cells} -> {'within' if ok else 'OUTSIDE'} the thrust ranges"
