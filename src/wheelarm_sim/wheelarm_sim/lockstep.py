"""The two nodes' lockstep loop without ROS: the simulator's run and the controller's tick.

What ``simulator`` (``clock_mode: lockstep``) and ``controller`` (``use_sim_time``) do
over DDS, in one process: each period the simulator's :class:`~wheelarm_sim.sim_run.SimRun`
delivers the sensor samples that fell due (after their latency, unless dropped) into the
controller's :class:`~wheelarm_control.tick.Samples`, the controller runs
:func:`~wheelarm_control.tick.tick` at the period's end, and the simulator applies the
command (clipped to its drive limits) and advances one period. The first SMC or LQR
command releases the plant, a FAULT command is noted, as in the node. So a study on
this loop runs the node path: the arm lift of the four-wheeled start, the sensor models,
the estimator, the start-up gating and the mode machine, on any plant of ``physics``.

One thing the nodes do not have: ``drive_delay_s``, the drives' own delay between a
command's stamp and the current it sets (a whole number of physics steps, less than a
period at most), for the randomised physics of ``wheelarm robustness --physics mujoco``.
"""

from __future__ import annotations

from typing import Any

from wheelarm_control.controller_config import ControllerConfig
from wheelarm_control.supervisor import Mode
from wheelarm_control.tick import Samples, initial_tick_state, tick, tick_config

from .sim_run import SimConfig, SimRun

__all__ = ["run_lockstep"]


def run_lockstep(
    sim: SimConfig,
    cfg: ControllerConfig,
    *,
    drive_delay_steps: int = 0,
    on_period: Any = None,
) -> tuple[SimRun, dict[str, Any]]:
    """Run the simulator and the controller in lockstep to ``sim.duration_steps``.

    Parameters
    ----------
    sim : SimConfig
        The simulator's configuration; its ``duration_steps`` must be > 0.
    cfg : ControllerConfig
        The controller's design (its rate must be the simulator's controller rate).
    drive_delay_steps : int
        The drives' delay [physics steps], in [0, steps_per_period].
    on_period : callable or None
        Called as ``on_period(run, tick_output)`` after each period (recording).

    Returns
    -------
    run : SimRun
        At the end (``run.verdict()``, ``run.summary(...)``).
    info : dict
        ``switch_time_s`` (plant time of the LQR switch, None if none),
        ``mode`` (the last mode's name), ``fault_reason``, ``saturated_ticks``.
    """
    per = sim.steps_per_period
    if sim.duration_steps <= 0:
        raise ValueError("run_lockstep needs duration_s > 0")
    if not 0 <= drive_delay_steps <= per:
        raise ValueError(f"drive_delay_steps = {drive_delay_steps}: must be in [0, {per}]")
    sm = Samples()

    def on_imu(t_ns: int, q1: float, _rate: float) -> None:
        sm.q1_rad = q1
        sm.imu_rx_ns = t_ns

    def on_gyro(t_ns: int, dq1: float) -> None:
        sm.dq1_rad_s = dq1
        sm.gyro_rx_ns = t_ns

    def on_joints(t_ns: int, wheel: float, arm: float, _wr: float, _ar: float) -> None:
        p = sm.joint_pos_rad
        p[0] = p[1] = wheel
        p[2] = p[3] = arm
        sm.joint_has_vel = False  # joint_states_style minimal: positions only
        sm.joint_stamp_ns = t_ns
        sm.joint_rx_ns = t_ns

    def on_true(_t: int, _x: tuple[float, ...]) -> None:
        return None

    run = SimRun(sim, 0, on_imu=on_imu, on_gyro=on_gyro, on_joints=on_joints, on_true=on_true)
    run.start()
    tc = tick_config(cfg)
    state = initial_tick_state()
    saturated = 0
    out = None
    while True:
        out = tick(tc, sm, state, run.now_ns)
        state = out.state
        saturated += out.saturated
        if out.mode == Mode.FAULT:
            run.note_fault(out.fault_reason or "the controller reported FAULT")
        if not run.live and out.mode in (Mode.SMC, Mode.LQR):
            run.release()
        u = run.currents(*out.u_a) or (0.0, 0.0)
        if drive_delay_steps and run.live:
            # the previous current holds until the drive has taken the new command
            if run.advance_to(run.j + drive_delay_steps):
                break
            run.u = u
            done = run.advance_to(run.j + per - drive_delay_steps)
        else:
            if run.live:
                run.u = u
            done = run.advance_to(run.j + per)
        if on_period is not None:
            on_period(run, out)
        if done:
            break
    sw = state.sup.switch_time_s  # on the controller's clock, from its first tick
    live_s = (run.live_j or 0) * sim.dt_ns * 1e-9
    return run, {
        # plant time: from the first live command (after the arm lift)
        "switch_time_s": None if sw != sw else sw + (state.epoch_ns or 0) * 1e-9 - live_s,
        "mode": out.mode.name,
        "fault_reason": state.sup.fault_reason,
        "saturated_ticks": saturated,
    }
