"""The plant in MuJoCo: the generated model (:mod:`wheelarm_sim.mjcf`) stepped by mujoco.

With :mod:`wheelarm_sim.render`, the only modules with ``import mujoco``; nothing else in
the project needs mujoco installed (the simulator imports it only for ``physics: mujoco``).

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

import math
import os
from collections.abc import Sequence

# mujoco picks its OpenGL backend once, at import: headless EGL, so that a renderer made
# later in the same process (render.py, report --video) works
os.environ.setdefault("MUJOCO_GL", "egl")
import mujoco
import numpy as np

from wheelarm_control import supervisor
from wheelarm_control.controller_config import ControllerConfig
from wheelarm_control.errors import ParamError
from wheelarm_control.paper_smc import paper_surface
from wheelarm_control.params import RobotParams

from .closed_loop import SimResult
from .mjcf import ACTUATORS, JOINTS, MjcfOptions, joint_state, project_state, robot_mjcf

__all__ = [
    "SKID_FRICTION",
    "SLIP_DRIFT_M",
    "SLIP_SPEED_M_S",
    "FloorWatch",
    "MujocoPlant",
    "MujocoStepper",
    "full_options",
    "simulate",
]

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


#: The body's friction on the floor under ``physics: mujoco`` [-]: a low-friction skid
#: (a PTFE or steel skid plate on a floor, 0.05-0.2): a body resting on its underside
#: with mu 1 never lifts (docs/MUJOCO.md), the paper's model assumes it leaves the floor
#: at once.
SKID_FRICTION = 0.1

#: A rear wheel slipped when its contact point moved faster than this over the floor
#: [m/s], or drifted further than :data:`SLIP_DRIFT_M`: MuJoCo's soft contacts creep
#: (measured at mu 1 from four wheels: peaks of 0.04 m/s at the SMC's first wheel
#: command, 0.6-1.1 mm of drift over the run); a slip is well beyond that.
SLIP_SPEED_M_S = 0.1
#: ... or drifted (|x - r q2| from the start) further than this [m].
SLIP_DRIFT_M = 0.005


def full_options(
    dt_s: float,
    *,
    integrator: str = "RK4",
    friction: float = 1.0,
    body_friction: float = SKID_FRICTION,
    **kw: object,
) -> MjcfOptions:
    """The full model of ``physics: mujoco``: everything on the floor, the body on a skid."""
    return MjcfOptions(
        timestep_s=dt_s,
        integrator=integrator,  # type: ignore[arg-type]
        friction=friction,
        body_friction=body_friction,
        **kw,  # type: ignore[arg-type]
    )


class FloorWatch:
    """What the floor saw: the body's contact, the rear wheels' slip.

    Sampled at the end of each stretch of steps the simulator asks for (every sensor
    sample and command: at least 100 Hz; stepping one step at a time in Python would
    cost a third of MuJoCo's own time). Times are MuJoCo's (since the reset) [s]. Slip
    is the axle's speed over the floor minus the wheels' rolling speed, ``dx - r dq2``
    (both wheels alike: the motion is planar); its integral is the drift ``x - r q2``
    from the start.
    """

    __slots__ = (
        "_body_geom", "_bx", "_floor", "_pitch", "_wl", "_wr", "body_contact", "landed_s",
        "left_s", "max_drift_m", "max_slip_m_s", "r", "x0_drift",
    )  # fmt: skip

    def __init__(self, plant: MujocoPlant) -> None:
        m = plant.model
        self.r = plant.robot.r
        self._body_geom = int(m.geom("body").id)
        self._floor = int(m.geom("floor").id)
        self._bx = plant._dadr["base_x"]
        self._pitch = plant._dadr["pitch"]
        self._wl, self._wr = plant._dadr["wheel_left"], plant._dadr["wheel_right"]
        self.body_contact = self._touching(plant.data)
        self.left_s = math.nan  # the body's last contact ended (lift-off)
        self.landed_s = math.nan  # first contact again after lift-off
        self.max_slip_m_s = 0.0
        self.max_drift_m = 0.0
        self.x0_drift = self._drift(plant)

    def _touching(self, d: mujoco.MjData) -> bool:
        b, f = self._body_geom, self._floor
        for i in range(d.ncon):
            c = d.contact[i]
            if (c.geom1 == b and c.geom2 == f) or (c.geom1 == f and c.geom2 == b):
                return True
        return False

    def _drift(self, plant: MujocoPlant) -> float:
        qp, a = plant.data.qpos, plant._qadr
        q2 = qp[a["pitch"]] + 0.5 * (qp[a["wheel_left"]] + qp[a["wheel_right"]])
        return float(qp[a["base_x"]] - self.r * q2)

    def slip(self, d: mujoco.MjData) -> float:
        """The slip speed now [m/s]: dx - r dq2."""
        v = d.qvel
        dq2 = v[self._pitch] + 0.5 * (v[self._wl] + v[self._wr])
        return float(v[self._bx] - self.r * dq2)

    def after_chunk(self, plant: MujocoPlant) -> None:
        """At the end of a stretch of steps: contact edges, the slip speed, the drift."""
        d = plant.data
        s = abs(self.slip(d))
        if s > self.max_slip_m_s:
            self.max_slip_m_s = s
        on = self._touching(d)
        t = float(d.time)
        if self.body_contact and not on:
            self.left_s = t
            self.landed_s = math.nan
        elif on and not self.body_contact and math.isnan(self.landed_s) and t > self.left_s:
            self.landed_s = t  # (t > nan is False: never before a lift-off)
        self.body_contact = on
        drift = abs(self._drift(plant) - self.x0_drift)
        if drift > self.max_drift_m:
            self.max_drift_m = drift


class MujocoStepper:
    """The simulator's plant in MuJoCo: held currents and push in, the project's state out.

    Parameters
    ----------
    robot : RobotParams
        The plant's robot.
    x0 : 6 floats
        The initial state [rad, rad/s].
    options : MjcfOptions
        The model (its timestep is the physics step): :meth:`MjcfOptions.idealised`
        (``physics: mujoco_ideal``) or :func:`full_options` (``physics: mujoco``). The
        paper's drives either way; the simulator clips the currents itself (no
        ctrlrange).
    watch : bool
        Keep a :class:`FloorWatch` (body contact, slip).
    """

    def __init__(
        self,
        robot: RobotParams,
        x0: Sequence[float],
        options: MjcfOptions,
        *,
        watch: bool = False,
    ) -> None:
        self.plant = MujocoPlant(robot, options)
        self.plant.reset(x0)
        self._bad = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self.floor = FloorWatch(self.plant) if watch else None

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
        if self.floor is not None:
            self.floor.after_chunk(p)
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
