"""What the controller node says about a run: one line per event, pure (no rclpy).

The node (:mod:`wheelarm_control.ros.node`) feeds every tick's mode, time and estimate to
:meth:`RunLog.tick` and logs the lines it returns, at their level:

* ``SMC started at t = ...``: the first tick in SMC (every sensor has arrived);
* ``switch SMC -> LQR at t = ...``: the latched switch to level 2;
* ``upright at t = ...``: the estimate inside :data:`wheelarm_control.metrics.UPRIGHT`
  in LQR, the first time of the run;
* ``FAULT at t = ...: <reason>; ... call ~/reset``: the fault, its reason and how to
  clear it (once per fault);

and :meth:`RunLog.idle` gives the line of the return to IDLE (deactivate, ~/stop).
Times are the node clock's [s] (sim time under ``use_sim_time``), and since the start.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Literal

from .metrics import UPRIGHT, UprightBand
from .supervisor import Mode

__all__ = ["Level", "RunLog"]

#: The log level of a line: the node logs it with get_logger().info / warn / error.
Level = Literal["info", "warn", "error"]


class RunLog:
    """The events of one run of the controller, as log lines (pure; reset per run).

    Parameters
    ----------
    reset_service : str
        The node's reset service, named in the FAULT line (e.g. ``/controller/reset``).
    band : UprightBand
        The upright band of the ``upright`` line.
    """

    def __init__(self, reset_service: str = "~/reset", band: UprightBand = UPRIGHT) -> None:
        self.reset_service = reset_service
        self.band = band
        self.reset()

    def reset(self) -> None:
        """A new run (activation, ~/start, ~/reset): every event may be said again."""
        self._mode: Mode | None = None
        self._t0: float | None = None
        self._upright = False

    def _since(self, t_s: float) -> str:
        return "" if self._t0 is None else f" ({t_s - self._t0:.2f} s after SMC started)"

    def tick(
        self, mode: Mode, t_s: float, x: Sequence[float], fault_reason: str = ""
    ) -> list[tuple[Level, str]]:
        """The lines of one tick (usually none).

        Parameters
        ----------
        mode : Mode
            The tick's mode.
        t_s : float, s
            The tick's time (node clock).
        x : sequence of 6 floats
            The state estimate [rad, rad/s].
        fault_reason : str
            The supervisor's reason in FAULT.
        """
        lines: list[tuple[Level, str]] = []
        prev = self._mode
        self._mode = mode
        if mode == Mode.SMC and prev != Mode.SMC and self._t0 is None:
            self._t0 = t_s
            lines.append(
                (
                    "info",
                    f"SMC started at t = {t_s:.3f} s: lifting from q1 = "
                    f"{math.degrees(x[0]):.1f} deg, q3 = {math.degrees(x[2]):.1f} deg",
                )
            )
        if mode == Mode.LQR and prev != Mode.LQR:
            lines.append(("info", f"switch SMC -> LQR at t = {t_s:.3f} s{self._since(t_s)}"))
        if mode == Mode.LQR and not self._upright and self.band.contains(x[0], x[2], x[4]):
            self._upright = True
            lines.append(
                (
                    "info",
                    f"upright at t = {t_s:.3f} s{self._since(t_s)}: {self.band.describe()}",
                )
            )
        if mode == Mode.FAULT and prev != Mode.FAULT:
            lines.append(
                (
                    "error",
                    f"FAULT at t = {t_s:.3f} s{self._since(t_s)}: "
                    f"{fault_reason or 'no reason given'}; zero current until cleared: call "
                    f"{self.reset_service} (ros2 service call {self.reset_service} "
                    "std_srvs/srv/Trigger) once the cause is gone",
                )
            )
        return lines

    def idle(self, t_s: float, why: str) -> tuple[Level, str]:
        """The line of the return to IDLE (zero current), e.g. why = ``"deactivated"``."""
        self._mode = Mode.IDLE
        return "info", f"back to IDLE at t = {t_s:.3f} s: zero current ({why})"
