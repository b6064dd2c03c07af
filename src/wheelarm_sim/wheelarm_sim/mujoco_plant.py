"""The plant in MuJoCo: the generated model (:mod:`wheelarm_sim.mjcf`) stepped by mujoco.

The only module with ``import mujoco``; nothing else in the project needs mujoco
installed (the simulator imports it only for ``physics: mujoco``).

:class:`MujocoPlant` holds one MjModel and MjData: set the project's state
(:meth:`~MujocoPlant.reset`), hold the drive currents (:meth:`~MujocoPlant.set_currents`),
step, read the project's state back (:attr:`~MujocoPlant.x`, through
:func:`wheelarm_sim.mjcf.project_state`). :func:`simulate` is the closed loop of
:func:`wheelarm_sim.closed_loop.simulate` (the controller sees the true state, sampled
and held at its rate) on this plant, one run, with the same :class:`SimResult`.
:class:`MujocoStepper` is the simulator's plant (:class:`wheelarm_sim.sim_run.SimRun`)
with ``physics: mujoco`` or ``mujoco_ideal``.
"""

from __future__ import annotations

from collections.abc import Sequence

import mujoco
import numpy as np

from wheelarm_control import supervisor
from wheelarm_control.controller_config import ControllerConfig
from wheelarm_control.errors import ParamError
from wheelarm_control.paper_smc import paper_surface
from wheelarm_control.params import RobotParams

from .closed_loop import SimResult
from .mjcf import ACTUATORS, JOINTS, MjcfOptions, joint_state, project_state, robot_mjcf

__all__ = ["MujocoPlant", "MujocoStepper", "simulate"]

_NAN6 = (float("nan"),) * 6


class MujocoPlant:
    """One MuJoCo model of the robot and its data; the project's state in and out.

    Parameters
    ----------
    robot : RobotParams
        The plant's robot (Table I).
    options : MjcfOptions or None
        Drives, rolling, contacts, step (None: the defaults).
    """

    def __init__(self, robot: RobotParams, options: MjcfOptions | None = None) -> None:
        self.robot = robot
        self.options = options or MjcfOptions()
        self.xml = robot_mjcf(robot, self.options)
        self.model = mujoco.MjModel.from_xml_string(self.xml)
        self.data = mujoco.MjData(self.model)
        m = self.model
        self._qadr = {n: int(m.joint(n).qposadr[0]) for n in JOINTS}
        self._dadr = {n: int(m.joint(n).dofadr[0]) for n in JOINTS}
        self._act = [int(m.actuator(n).id) for n in ACTUATORS]
        self._body = int(m.body("body").id)
        self.dt_s = float(m.opt.timestep)

    def reset(self, x: Sequence[float]) -> None:
        """Put the robot in the project's state x = (q1, q2, q3, dq1, dq2, dq3), time 0."""
        mujoco.mj_resetData(self.model, self.data)
        pos, vel = joint_state(tuple(x), self.robot.r)
        d = self.data
        for n in JOINTS:
            d.qpos[self._qadr[n]] = pos[n]
            d.qvel[self._dadr[n]] = vel[n]
        mujoco.mj_forward(self.model, d)

    def set_currents(self, u1: float, u2: float) -> None:
        """Hold the arm (u1) and wheel (u2) motor currents [A], the same on both sides."""
        c = self.data.ctrl
        a = self._act
        c[a[0]] = c[a[1]] = u1
        c[a[2]] = c[a[3]] = u2

    def set_push(self, tau_nm: float) -> None:
        """An external pitch torque on the body [N m] about +y (held until changed)."""
        self.data.xfrc_applied[self._body, 4] = tau_nm

    def step(self, n: int = 1) -> None:
        """Advance n MuJoCo steps."""
        mujoco.mj_step(self.model, self.data, nstep=n)

    @property
    def x(self) -> tuple[float, float, float, float, float, float]:
        """The project's state (q1, q2, q3 [rad], dq1, dq2, dq3 [rad/s])."""
        qp, qv = self.data.qpos, self.data.qvel
        pos = {n: float(qp[a]) for n, a in self._qadr.items()}
        vel = {n: float(qv[a]) for n, a in self._dadr.items()}
        return project_state(pos, vel)

    @property
    def base_xz(self) -> tuple[float, float]:
        """The axle's travel along the floor and its height change [m] (slides)."""
        qp = self.data.qpos
        return float(qp[self._qadr["base_x"]]), float(qp[self._qadr["base_z"]])

    @property
    def time_s(self) -> float:
        """MuJoCo's time [s] since the reset."""
        return float(self.data.time)


class MujocoStepper:
    """The simulator's plant in MuJoCo: held currents and push in, the project's state out.

    Parameters
    ----------
    robot : RobotParams
        The plant's robot.
    x0 : 6 floats
        The initial state [rad, rad/s].
    dt_s : float
        The physics step [s] (MuJoCo's timestep).
    ideal : bool
        True: where the model holds (:meth:`MjcfOptions.idealised`); False: the floor with
        contacts and friction (:class:`MjcfOptions` defaults). The paper's drives either
        way; the simulator clips the currents itself (no ctrlrange).
    """

    def __init__(
        self, robot: RobotParams, x0: Sequence[float], dt_s: float, *, ideal: bool
    ) -> None:
        opts = MjcfOptions.idealised(timestep_s=dt_s) if ideal else MjcfOptions(timestep_s=dt_s)
        self.plant = MujocoPlant(robot, opts)
        self.plant.reset(x0)
        self._bad = int(mujoco.mjtWarning.mjWARN_BADQACC)

    def advance(self, u: tuple[float, float], n: int, tau_nm: float = 0.0) -> tuple[float, ...]:
        """n steps with the currents u (arm, wheel) [A] and the push tau_nm [N m] held.

        Returns the state; all NaN once MuJoCo found its accelerations non-finite (it
        would reset itself to the upright pose and go on: the simulator must see it).
        """
        p = self.plant
        warnings = p.data.warning[self._bad].number
        p.set_currents(*u)
        p.set_push(tau_nm)
        p.step(n)
        if p.data.warning[self._bad].number != warnings:
            return _NAN6
        return p.x


def simulate(
    cfg: ControllerConfig,
    x0: Sequence[float],
    duration_s: float = 10.0,
    *,
    options: MjcfOptions | None = None,
    robot: RobotParams | None = None,
    rate_hz: float = 100.0,
) -> SimResult:
    """One closed loop, controller at rate_hz on the true state, MuJoCo as the plant.

    Parameters
    ----------
    cfg : ControllerConfig
        From :func:`wheelarm_control.controller_config.make_config` (the controller's model).
    x0 : 6 floats
        Initial state [rad, rad/s].
    duration_s : float
        A positive multiple of the MuJoCo step [s].
    options : MjcfOptions or None
        The MuJoCo model (None: :class:`MjcfOptions` defaults); its timestep is the step.
    robot : RobotParams or None
        The plant's robot; None = cfg's.
    rate_hz : float
        Controller rate [Hz]; 1/rate_hz must be a whole number of MuJoCo steps.

    Returns
    -------
    SimResult
        As :func:`wheelarm_sim.closed_loop.simulate`, no batch axes, every MuJoCo step.
    """
    plant = MujocoPlant(robot or cfg.robot, options)
    dt = plant.dt_s
    sub = round(1.0 / (rate_hz * dt)) if rate_hz > 0 else 0
    n = round(duration_s / dt)
    if sub < 1 or abs(sub * dt * rate_hz - 1.0) > 1e-9:
        raise ParamError(f"rate_hz = {rate_hz!r}: 1/rate_hz must be a multiple of {dt:g} s")
    if n < 1 or abs(n * dt - duration_s) > 1e-9 * max(1.0, duration_s):
        raise ParamError(f"duration_s = {duration_s!r}: must be a positive multiple of {dt:g} s")
    plant.reset(x0)
    st = supervisor.initial_state()
    xs = np.empty((n + 1, 6))
    us = np.empty((n + 1, 2))
    modes = np.empty(n + 1, dtype=np.int8)
    sat = np.empty(n + 1, dtype=bool)
    u: tuple[float, float] = (0.0, 0.0)
    saturated = False
    for i in range(n + 1):
        x = plant.x
        if i % sub == 0:
            out = supervisor.step(cfg, st, x, i * dt)
            st, u, saturated = out.state, out.u_a, out.saturated
            plant.set_currents(*u)
        xs[i], us[i], modes[i], sat[i] = x, u, int(st.mode), saturated
        if i < n:
            plant.step()
    q, dq = np.ascontiguousarray(xs[:, :3]), np.ascontiguousarray(xs[:, 3:])
    th, dth, s = paper_surface(cfg.consts, cfg.ctrl, q, dq)
    return SimResult(
        t=np.arange(n + 1) * dt,
        q=q,
        dq=dq,
        u=us,
        s=s,
        theta_g=th,
        dtheta_g=dth,
        mode=modes,
        saturated=sat,
        switch_time_s=np.array(float(st.switch_time_s)),
    )
