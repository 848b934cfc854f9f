"""Issue 26 scenario (b): an aerial manipulator's end effector pushes a wall with a set force,
the plain vehicle (its arm under its own joint PD, no outer loop) against Quad-IO.

The task is the scenario's ``[arm_wall]`` (:class:`~ioext_pin.sim.arm_reference.ArmWallTask`)
against its ``[wall]`` (:class:`~ioext_pin.sim.contact.Wall`: Hunt-Crossley normal force and
regularised friction) touched by the end-effector frame's origin only: the contact force ``F``
(world, on the robot) enters the plant as the generalized force ``J^T F`` (``J`` the frame's
``LOCAL_WORLD_ALIGNED`` translation Jacobian at that state). The base flies the scenario's
``[reference]`` (a ``line``, usually at rest). The end effector goes from where it starts to
the static depth ``d* = (force / k_c)^(2/3)`` beyond the wall along the wall's normal (which must
be a world axis among the ``ee_p*`` outputs), minimum-snap from ``approach_start`` over
``approach_duration``; the other ``ee_p*`` axes hold.

- ``quad-io``: the outer loop of :mod:`ioext_pin.sim.manipulator` (compensator, reference
  assignment, the certified controller as a black box) with integral action on the outputs of
  ``integral_outputs`` (the contact force is a disturbance the model does not have), and the
  end effector's reference along the normal plus ``c``, ``c' = force_gain (force - F_n)`` once
  the approach is done (the measured normal force: a force sensor at the end effector);
- ``quad``: the certified controller alone on the base's reference; the arm's joints under
  ``tau = K_p (q_r - q) - K_d dq + g(q)`` (``g``: the nominal model's gravity torques at the
  state), ``q_r`` from home to ``q_c + K_p^-1 J(q_c)^T force n`` along the same profile, ``q_c``
  the inverse kinematics of the contact point (base where it started): the PD presses with the
  set force if the base does not move.

Both fly the same true plant (the scenario's ``mass_mismatch`` ``dm`` scales every body's mass
and rotational inertia by ``1 + dm``: the total mass is ``(1 + dm) m``, the CoM stays), the same
actuation noise (``[noise_model]`` on ``f3, tau_x, tau_y, tau_z`` and, as the group
``auxiliary``, on each joint torque), the same reference perturbations on the certified
controller's reference slots, from the same seed. RK4 with ``substeps`` per control step, the
commands held. Statuses (:mod:`ioext_pin.sim.status`): a run also stops at the joint limits, and
a completed run is infeasible when a rotor's thrust or a joint's torque left its range
(``[-effort, effort]``) beyond the ``[limits]`` tolerances. Torque-driven joints only.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from typing import Any

import casadi as ca
import numpy as np
import pinocchio as pin

from ioext_pin.engine.tracking import tracking_law
from ioext_pin.errors import ConfigError, SingularityError
from ioext_pin.platforms.manipulator import Manipulator
from ioext_pin.platforms.manipulator_plant import ManipulatorPlant
from ioext_pin.platforms.manipulator_problem import ManipulatorProblem
from ioext_pin.sim.arm_hold import ArmKinematics, inverse_kinematics
from ioext_pin.sim.arm_reference import ArmMotion, ArmReference, snap_profile
from ioext_pin.sim.manipulator import ArmSimulation, GammaCondition, SteppedBlocks
from ioext_pin.sim.noise import noise_channels
from ioext_pin.sim.result import RecordLayout, SimResult, actuator_usage
from ioext_pin.sim.scenario import Scenario
from ioext_pin.sim.status import SINGULAR, StatusChecker, feasibility_status

__all__ = ["ArmWallSimulation", "scaled_manipulator", "contact_metrics", "WALL_CONTROLLERS"]

#: the two controllers compared
WALL_CONTROLLERS = ("quad", "quad-io")


def _slot_jacobian(problem: ManipulatorProblem) -> ca.Function:
    """``x -> d y_i^(k) / dx`` for every slot ``k < rho_i`` (output-major, ``sum(rho) x n``)."""
    x = ca.SX.sym("x", problem.n)
    return ca.Function("slot_jacobian", [x], [ca.jacobian(problem.output_derivatives_fn(x), x)])


def scaled_manipulator(manip: Manipulator, factor: float) -> Manipulator:
    """``manip`` with every body's mass and rotational inertia times ``factor`` (the CoM and the
    joints as they are): the true plant of a mass mismatch ``factor - 1``."""
    model = pin.Model(manip.model)
    for i in range(1, model.njoints):
        inertia = model.inertias[i]
        model.inertias[i] = pin.Inertia(inertia.mass * factor, inertia.lever,
                                        inertia.inertia * factor)
    return dataclasses.replace(manip, model=model)


class _InternalA:
    """``metric(X, "cond")``: the condition number of the certified controller's ``A`` (the
    plain vehicle's decoupling matrix), what :class:`StatusChecker` reads."""

    def __init__(self, problem: ManipulatorProblem) -> None:
        self.problem = problem

    def metric(self, X: np.ndarray, name: str) -> np.ndarray:
        out = np.full(len(X), np.inf)
        for i, x in enumerate(X):
            if np.all(np.isfinite(x)):
                s = np.linalg.svd(self.problem.internal_A(x), compute_uv=False)
                out[i] = s[0] / s[-1] if s[-1] > 0 else np.inf
        return out


class ArmWallSimulation:
    """Scenario (b) for one controller (module docstring); :meth:`run` flies it."""

    def __init__(self, scenario: Scenario, controller: str,
                 problem: ManipulatorProblem | None = None) -> None:
        if controller not in WALL_CONTROLLERS:
            raise ConfigError(f"controller must be quad or quad-io, got {controller!r}")
        task, wall = scenario.arm_wall, scenario.wall
        if wall is None or not task.force > 0.0:
            raise ConfigError("the wall scenario needs a [wall] table and arm_wall.force > 0")
        if scenario.saturation:
            raise ConfigError("saturation = True: the wall scenario judges the limits, it does "
                              "not clip (set it off)")
        quiet = scenario.replace(noise=False, ref_perturbation=False, mass_mismatch=0.0,
                                 inertia_mismatch=0.0, integral=False, wall=None,
                                 controller="quad-io")
        self.sim = ArmSimulation(quiet, problem)
        manip = self.sim.manip
        if any(j.actuator != "torque" for j in manip.joints):
            raise ConfigError(f"{manip.name}: the wall scenario's plain arm is a joint PD on "
                              "torque-driven joints (this arm has servos)")
        axis = [a for a in range(3) if abs(wall.normal[a]) == 1.0]
        names = self.sim.problem.output_names
        if not axis or f"ee_p{'xyz'[axis[0]]}" not in names:
            raise ConfigError(f"wall.normal = {list(wall.normal)}: the wall scenario needs a "
                              "normal along a world axis that is an ee_p* output of the platform "
                              f"(outputs: {', '.join(names)})")
        if scenario.inertia_mismatch:
            raise ConfigError("inertia_mismatch: the wall scenario's mismatch is mass_mismatch "
                              "(every body scaled); set it to 0")
        self.scenario, self.controller, self.task, self.wall = scenario, controller, task, wall
        self.axis = axis[0]
        self.problem = self.sim.problem
        self.manip: Manipulator = manip
        self.plant = ManipulatorPlant(scaled_manipulator(manip, 1.0 + scenario.mass_mismatch))
        self.nominal = manip.model.createData()
        self.fid = manip.model.getFrameId(manip.end_effector)
        integral = scenario.integral_names(names) if controller == "quad-io" else ()
        self.gains = scenario.gains.tracking(names, self.sim.rho, integral=integral)
        self.depth = (task.force / wall.stiffness) ** (2.0 / 3.0)
        self._slot_jacobian = _slot_jacobian(self.problem)
        home = manip.home_configuration()
        #: the plain vehicle's hover trim: the torque about the base origin (N m, base frame)
        #: that holds the arm's weight at home (the nominal model's generalized gravity)
        self.trim = (pin.computeGeneralizedGravity(manip.model, self.nominal, home)[3:6]
                     if controller == "quad" else np.zeros(3))

    # -- the contact --------------------------------------------------------------------------
    def contact(self, z: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(F, J^T F, p)`` at the plant state ``z``: the contact force on the robot (N,
        world), its generalized force (Pinocchio's velocity coordinates) and the end effector's
        position (m, world), on the true plant."""
        plant = self.plant
        qp, vp = plant.configuration(z)
        J = pin.computeFrameJacobian(plant.model, plant.data, qp, self.fid,
                                     pin.LOCAL_WORLD_ALIGNED)[:3]
        p = plant.data.oMf[self.fid].translation.copy()
        F = np.array(self.wall.force(p.tolist(), (J @ vp).tolist()))   # the law on floats
        return F, J.T @ F, p

    def derivative(self, x: np.ndarray, c1: np.ndarray, u2: np.ndarray) -> np.ndarray:
        """``z'`` of the true plant (``x = [z, f3, df3]``, only ``z`` read) under the applied
        ``c1 = [f3, tau]`` (N, N m), the joint torques ``u2`` (N m) and the contact force on the
        end effector."""
        nz = self.sim.nz
        _, generalized, _ = self.contact(x[:nz])
        return self.plant.derivative(x[:nz], c1, u2, external=generalized)

    def _step(self, x: np.ndarray, d2f3: float, f3_noise: float, tau: np.ndarray,
              u2: np.ndarray, dt: float, substeps: int) -> np.ndarray:
        """``x(t + dt)``: RK4, ``substeps`` steps; the thrust is the state ``f3`` plus
        ``f3_noise`` (N), its second derivative ``d2f3``, the torque ``tau`` and the joint
        torques ``u2`` held."""
        nz, h = self.sim.nz, dt / substeps

        def rate(s: np.ndarray) -> np.ndarray:
            c1 = np.concatenate([[s[nz] + f3_noise], tau])
            return np.concatenate([self.derivative(s, c1, u2), [s[nz + 1], d2f3]])

        for _ in range(substeps):
            k1 = rate(x)
            k2 = rate(x + h / 2 * k1)
            k3 = rate(x + h / 2 * k2)
            k4 = rate(x + h * k3)
            x = x + h / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
        return x

    def contact_rates(self, x: np.ndarray, generalized: np.ndarray) -> np.ndarray:
        """What the measured contact force adds to the rate of each output slot ``y_i^(k)``
        (output-major, ``k < rho_i``): ``d y_i^(k)/dx`` times the change of ``x'`` its
        generalized force makes on the nominal model (the accelerations it causes; its own
        rate of change is not measured). Quad-IO adds them to the measured slots
        ``y_i^(k+1)`` and takes the last of each output off ``w``."""
        nz, nominal = self.sim.nz, self.sim.plant
        zero_c1, zero_c2 = np.zeros(4), np.zeros(len(self.manip.joints))
        change = (nominal.derivative(x[:nz], zero_c1, zero_c2, external=generalized)
                  - nominal.derivative(x[:nz], zero_c1, zero_c2))
        return np.asarray(self._slot_jacobian(x), float)[:, :nz] @ change

    # -- the plain arm ------------------------------------------------------------------------
    def _pd_target(self, x0: np.ndarray) -> np.ndarray:
        """The plain arm's joint set-point ``q_c + K_p^-1 J(q_c)^T force n`` (rad)."""
        manip, n = self.manip, np.array(self.wall.normal)
        held = tuple("xyz".index(o[-1]) for o in self.problem.output_names
                     if o in ("ee_px", "ee_py", "ee_pz"))
        free = tuple(range(len(manip.joints)))
        psi = x0[self.problem.state_names.index("psi")]
        kin = ArmKinematics(manip, held, free, psi)
        home = kin.q.copy()
        move = (self.wall.offset + self.depth - self._start_depth(x0)) * n
        goal = kin.r(home) + move[list(held)]
        q_c = inverse_kinematics(kin, goal, home)
        if q_c is None:
            raise ConfigError(f"{manip.name}: the contact point {self.depth:.3g} m beyond the "
                              "wall is out of the arm's reach")
        qp = np.r_[np.zeros(6), 1.0, q_c]
        J = pin.computeFrameJacobian(manip.model, self.nominal, qp, self.fid,
                                     pin.LOCAL_WORLD_ALIGNED)[:3, 6:]
        return q_c + J.T @ (self.task.force * n) / self.task.joint_stiffness

    def _start_depth(self, x0: np.ndarray) -> float:
        """``n . p_ee`` (m) at the initial state."""
        _, _, p = self.contact(x0[:self.sim.nz])
        return float(np.dot(self.wall.normal, p))

    def _plain_torques(self, x: np.ndarray, q_r: np.ndarray) -> np.ndarray:
        """The joint PD with gravity compensation (nominal model) at the state ``x``."""
        nz, nj, task = self.sim.nz, len(self.manip.joints), self.task
        qp, _ = self.sim.plant.configuration(x[:nz])
        g = pin.computeGeneralizedGravity(self.manip.model, self.nominal, qp)[6:]
        q, dq = x[12:12 + nj], x[12 + nj:12 + 2 * nj]
        return task.joint_stiffness * (q_r - q) - task.joint_damping * dq + g

    # -- the run ------------------------------------------------------------------------------
    def _noise(self, rng: np.random.Generator, steps: int) -> np.ndarray:
        """(steps, 4 + joints) actuation noise ``[f3, tau, joint torques]`` (zeros when off)."""
        sc = self.scenario
        joints = tuple(j.channel for j in self.manip.joints)
        if not sc.noise:
            return np.zeros((steps, 4 + len(joints)))
        names = noise_channels(joints)
        q = sc.noise_model.channel_q(names, float(self.manip.vehicle.weight),
                                     np.ones(3))
        n = sc.noise_model.sample(rng, steps, sc.dt, len(names), q=q)
        return np.c_[n[:, len(joints):], n[:, :len(joints)]]

    def run(self, seed: int = 0, progress: Callable[[float], None] | None = None) -> SimResult:
        """Fly the scenario with the random streams of ``seed``."""
        sc, problem, sim, task = self.scenario, self.problem, self.sim, self.task
        dt, steps, sub = sc.dt, sc.steps, sc.substeps
        nz, p1, nj = sim.nz, problem.p1, len(self.manip.joints)
        rng = np.random.default_rng(seed)
        x = sim.initial_state()
        n = np.array(self.wall.normal)
        start = self._start_depth(x)
        line = (self.wall.offset + self.depth - start) * n
        motion = ArmMotion(line=(float(line[0]), float(line[1]), float(line[2])),
                           line_start=task.approach_start,
                           line_duration=task.approach_duration, follow_base=False)
        y0 = sim.plant.outputs(x[:nz], problem.output_names)
        ref = ArmReference(sc.reference, motion, problem.output_names, sim.rho, y0)
        n_refs = problem.system.internal_controller_fn.size1_in(1)
        noise = self._noise(rng, steps + 1)
        perturb = (sc.perturbation.sample(rng, steps + 1, n_refs) if sc.ref_perturbation
                   else np.zeros((steps + 1, n_refs)))
        layout = RecordLayout(p=problem.p, m=problem.m, k=0, r=len(sim.mixer), v=4, s=n_refs)
        sl = layout.slices
        times = np.arange(steps + 1) * dt
        xs = np.full((steps + 1, problem.n), np.nan)
        recs = np.full((steps + 1, layout.width), np.nan)
        metric = GammaCondition(problem) if self.controller == "quad-io" else _InternalA(problem)
        checker = StatusChecker(sc.limits, times, metric,
                                "Gamma" if self.controller == "quad-io" else "internal A",
                                layout, problem.output_names, problem.state_names)
        rho = np.array(sim.rho)
        first = np.r_[0, np.cumsum(rho + 1)][:-1]
        normal_slot = first[problem.output_names.index(f"ee_p{'xyz'[self.axis]}")]
        n_primary = int(sum(problem.rho1) + p1)
        measured = np.r_[0, np.cumsum(rho)]            # slot offsets of the measured orders
        tops = measured[1:] - 1
        shifted = np.array([measured[i] + k for i, r in enumerate(rho) for k in range(1, r)],
                           dtype=int)
        q_r_end = self._pd_target(x) if self.controller == "quad" else None
        q_home = np.array([j.home for j in self.manip.joints])
        zeta = np.zeros(len(self.gains.integral_indices))
        integral_outputs = list(self.gains.integral_indices)
        correction = 0.0
        hold_from = task.approach_start + task.approach_duration
        stop: tuple[int, str] | None = None
        blocks = SteppedBlocks(checker, xs, recs, progress)
        end = steps + 1
        for k in range(steps + 1):
            xs[k] = x
            if not np.all(np.isfinite(x)):
                end = k + 1
                break
            if sim.joints_outside(x[None, :])[0]:
                stop = sim.joint_stop(k, x, times)
                end = k
                break
            F, generalized, p_ee = self.contact(x[:nz])
            fn = max(0.0, -float(np.dot(F, n)))
            try:
                yd = ref.slots()
                if self.controller == "quad-io":
                    yd[normal_slot] += correction * n[self.axis]
                    if ref.t >= hold_from:
                        yd[normal_slot + 1] += task.force_gain * (task.force - fn) * n[self.axis]
                    rates = self.contact_rates(x, generalized)
                    derivs = problem.output_derivatives(x)
                    derivs[shifted] += rates[shifted - 1]
                    w = tracking_law(self.gains, yd, derivs, zeta) - rates[tops]
                    u = problem.compensator(x, w)
                    refs = problem.reference_assignment(x, u[:p1]) + perturb[k]
                    u2 = u[p1:]
                else:
                    assert q_r_end is not None
                    s = snap_profile(ref.t, task.approach_start, task.approach_duration, 0)[0]
                    refs = yd[:n_primary] + perturb[k]
                    u2 = self._plain_torques(x, q_home + (q_r_end - q_home) * s)
                    u = np.concatenate([yd[first[:p1] + rho[:p1]], u2])
                v1 = sim.controller(x[:problem.system.n1], refs)
            except SingularityError as exc:
                stop, end = (k, f"{SINGULAR} at t = {times[k]:.3f} s: {exc}"), k
                break
            applied = np.concatenate([x[nz:nz + 1], v1[1:4] + self.trim]) + noise[k, :4]
            row = recs[k]
            row[sl["y"]] = sim.plant.outputs(x[:nz], problem.output_names)
            row[sl["yd"]] = yd[first]
            row[sl["u"]] = np.concatenate([u[:p1], u2])
            row[sl["contact_force"]] = F
            row[sl["tip_position"]] = p_ee
            row[sl["rotor_thrust"]] = sim.mixer @ applied
            row[sl["v1"]] = v1
            row[sl["refs"]] = refs
            if k == steps:
                break
            if self.controller == "quad-io":
                zeta = zeta + dt * (yd[first[integral_outputs]] - row[sl["y"]][integral_outputs])
                if ref.t >= hold_from:
                    correction += dt * task.force_gain * (task.force - fn)
            x = self._step(x, float(v1[0]), float(noise[k, 0]), applied[1:],
                           u2 + noise[k, 4:4 + nj], dt, sub)
            ref.advance(dt)
            if blocks.stepped(k):
                break
        blocks.finish(end)
        if checker.bad is None and stop is not None:
            checker.mark(*stop)
        last = checker.bad if checker.bad is not None else end
        return self._result(times, xs, recs, layout, last, checker.status, seed)

    def _result(self, times: np.ndarray, xs: np.ndarray, recs: np.ndarray,
                layout: RecordLayout, n: int, status: str, seed: int) -> SimResult:
        """The run's :class:`SimResult`, judged for the rotors' and the joints' limits."""
        sc, sim, problem, sl = self.scenario, self.sim, self.problem, layout.slices
        rotors = self.manip.vehicle.legacy_rotors
        rotor_limits = np.array([[r.thrust_min, r.thrust_max] for r in rotors])
        rotor_names = tuple(r.name for r in rotors)
        joints = self.manip.joints
        torque_limits = np.array([[-j.effort, j.effort] for j in joints])
        torques = recs[:n, sl["u"]][:, problem.p1:problem.p1 + len(joints)]
        joint_usage = actuator_usage(torques, torque_limits, tuple(j.channel for j in joints))
        usage: list[dict[str, Any]] | None = None
        if status == "completed":
            usage = actuator_usage(recs[:n, sl["rotor_thrust"]], rotor_limits, rotor_names)
            status = (feasibility_status(usage, sc.limits)
                      or feasibility_status(joint_usage, sc.limits, kind="joint", unit="N m")
                      or status)
        config = {"scenario": sc.name, "controller": self.controller, "seed": seed,
                  "platform": str(sc.platform_path), "backend": "pinocchio", "dt": sc.dt,
                  "substeps": sc.substeps, "duration": sc.duration, "manipulator": True,
                  "input_names": list(problem.input_names),
                  "end_effector": self.manip.end_effector, "relative_degree": list(sim.rho),
                  "wall": self.wall.to_dict(), "arm_wall": dataclasses.asdict(self.task),
                  "noise": sc.noise, "ref_perturbation": sc.ref_perturbation,
                  "mass_mismatch": sc.mass_mismatch, "contact_depth_m": self.depth,
                  "integral_outputs": [problem.output_names[i]
                                       for i in self.gains.integral_indices],
                  "joint_torques": joint_usage}
        return SimResult(t=times[:n], x=xs[:n], y=recs[:n, sl["y"]], yd=recs[:n, sl["yd"]],
                         u=recs[:n, sl["u"]], contact_force=recs[:n, sl["contact_force"]],
                         tip_position=recs[:n, sl["tip_position"]],
                         aux_thrust=np.zeros((n, 0)),
                         rotor_thrust=recs[:n, sl["rotor_thrust"]], status=status,
                         state_names=problem.state_names, output_names=problem.output_names,
                         rotor_names=rotor_names, rotor_limits=rotor_limits, config=config,
                         v1=recs[:n, sl["v1"]], internal_reference=recs[:n, sl["refs"]],
                         usage=usage)


def contact_metrics(result: SimResult, force: float, hold_from: float,
                    settle: float = 2.0) -> dict[str, Any]:
    """The comparison's numbers for one run: over the hold window ``t >= hold_from + settle``
    (s), the mean and max ``|F_n - force|`` (N), the share of samples out of contact
    (``F_n = 0``) and how many times contact was lost (after the first touch), the run's
    ``t_end`` and ``status``; ``None`` where the run ended before the window."""
    fn = result.contact_normal_force
    touched = np.flatnonzero(fn > 0.0)
    window = result.t >= hold_from + settle
    losses = 0
    if touched.size:
        after = fn[touched[0]:] > 0.0
        losses = int(np.count_nonzero(after[:-1] & ~after[1:]))
    out: dict[str, Any] = {"status": result.status, "t_end": result.t_end,
                           "first_contact_s": float(result.t[touched[0]]) if touched.size
                           else None, "contact_losses": losses}
    if window.any():
        err = np.abs(fn[window] - force)
        out |= {"force_error_mean": float(err.mean()), "force_error_max": float(err.max()),
                "force_mean": float(fn[window].mean()),
                "out_of_contact_fraction": float(np.mean(fn[window] <= 0.0))}
    else:
        out |= {"force_error_mean": None, "force_error_max": None, "force_mean": None,
                "out_of_contact_fraction": None}
    return out
