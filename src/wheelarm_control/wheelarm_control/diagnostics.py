"""The controller's diagnostic status, pure: what /diagnostics says at ~1 Hz."""

from __future__ import annotations

import math

from .node_params import Runtime
from .supervisor import Mode, SupervisorState
from .tick import Samples

__all__ = ["controller_status"]

_MODE_NAMES = {int(m): m.name for m in Mode}


def controller_status(
    rt: Runtime,
    mode: Mode,
    sup: SupervisorState,
    x: tuple[float, ...],
    joint_pos: list[float],
    ticks: int,
    saturated_ticks: int,
    compute_max_s: float,
    samples: Samples | None = None,
) -> tuple[str, str, dict[str, str]]:
    """Level ("OK", "WARN", "ERROR"), message and key/value pairs of the status."""
    if mode == Mode.FAULT:
        level, message = "ERROR", f"FAULT: {sup.fault_reason}"
    elif mode == Mode.IDLE:
        level, message = "WARN", "IDLE: waiting for imu/data, gyro/data and joint_states"
    else:
        level, message = "OK", _MODE_NAMES[int(mode)]
    p = joint_pos
    values = {
        "mode": _MODE_NAMES[int(mode)],
        "ticks": str(ticks),
        "saturated_ticks": str(saturated_ticks),
        "compute_time_max_s": f"{compute_max_s:.6f}",
        "q1_deg": f"{math.degrees(x[0]):.3f}",
        "q2_deg": f"{math.degrees(x[1]):.3f}",
        "q3_deg": f"{math.degrees(x[2]):.3f}",
        "wheel_left_rad": f"{p[0]:.6f}",
        "wheel_right_rad": f"{p[1]:.6f}",
        "arm_left_rad": f"{p[2]:.6f}",
        "arm_right_rad": f"{p[3]:.6f}",
        "wheel_left_minus_right_rad": f"{p[0] - p[1]:.6f}",
        "arm_left_minus_right_rad": f"{p[2] - p[3]:.6f}",
        "switch_time_s": f"{sup.switch_time_s:.3f}",
        "proposition1_margin": f"{rt.cfg.proposition1_margin:.6g}",
        "gamma": f"{rt.gamma:.6g}",
    }
    if samples is not None:
        for topic, n in samples.rejected.items():  # samples refused by the stamp rules
            values[f"rejected_{topic}"] = str(n)
        if samples.last_rejection:
            values["last_rejection"] = samples.last_rejection
    return level, message, values
