"""The control period, watched from outside the executor: a lost period is a fault.

rclpy's EventsExecutor runs every callback from one FIFO queue, and its timers go
through that queue too: the timer's due time, then its dispatch, each wait behind every
event already queued. A sensor that floods the node (tens of thousands of messages a
second, one event each) grows that queue faster than the executor drains it, and the
control timer runs hundreds of milliseconds late while the last command stays on the
wire. No callback group and no cheaper callback can help from inside the queue, and a
gate in the subscription callback sees only the messages the executor gets round to.

:class:`PeriodWatch` is a plain thread beside the executor. The tick reports each control
step (:meth:`PeriodWatch.stepped`, under :attr:`PeriodWatch.lock`); while the last step
was driving (SMC/LQR), a step overdue by :func:`lost_after_s` of wall time calls
``on_lost(reason, topic)`` once, under the same lock: the node latches FAULT and sends
zero current from this thread. On wall time a loop that runs but slowly is a fault too:
fewer than a quarter of the steps due in the last 2 s of driving (:func:`period_degraded`).
The reason names the busiest input in that time, and calls it a flood when it came
faster than :data:`~wheelarm_control.flood.FLOOD_MAX_RATE_HZ`.

The bounds are generous on purpose (no false fault on a loaded machine): a step 0.25 s
late at 100 Hz is 25 periods lost; two CPU burners beside the stack delay it by about
16 ms. A watch thread that was itself held up (the whole process paused) starts over
instead of blaming the executor.
"""

from __future__ import annotations

import math
import threading
import time
from collections import deque
from collections.abc import Callable, Mapping

from .flood import FLOOD_MAX_RATE_HZ

__all__ = [
    "DEGRADED_SHARE",
    "DEGRADED_WINDOW_S",
    "LOST_MIN_S",
    "LOST_PERIODS",
    "LOST_SIM_TIME_FACTOR",
    "WATCH_PERIOD_S",
    "PeriodWatch",
    "busiest",
    "degraded",
    "lost_after_s",
    "period_degraded",
    "period_lost",
]

#: The least wall time without a control step that counts as a lost period [s].
LOST_MIN_S = 0.25
#: ... and at least this many control periods (a slow loop gets as many periods).
LOST_PERIODS = 10
#: On use_sim_time: this many times the clock watch's bound [s, wall]. A simulator slower
#: than real time spaces the steps in wall time, and a /clock that stops is the clock
#: watch's fault; from outside the executor the two look the same (the /clock callback
#: waits in the same queue), so the period watch speaks only after the clock watch could.
LOST_SIM_TIME_FACTOR = 2.0
#: How often the watch thread looks [s, wall].
WATCH_PERIOD_S = 0.02
#: A loop that runs but slowly: fewer than this share of the steps due in the last
#: :data:`DEGRADED_WINDOW_S` of driving is a fault too (a flood spaced the steps at
#: 50-150 ms, each gap below the lost bound: about 15 a second). Generous: the start of
#: three Python processes beside the stack on this loaded 2-core machine slowed the loop
#: to 46 of 100 a second.
DEGRADED_SHARE = 0.25
#: The window of that count [s, wall].
DEGRADED_WINDOW_S = 2.0


def lost_after_s(period_s: float, clock_timeout_s: float | None = None) -> float:
    """Wall time without a control step after which the period counts as lost [s].

    ``clock_timeout_s``: on use_sim_time, the clock watch's bound [s, wall] (infinite
    when it is off: then so is this); None on wall time.
    """
    bound = max(LOST_MIN_S, LOST_PERIODS * period_s)
    if clock_timeout_s is None:
        return bound
    return max(bound, LOST_SIM_TIME_FACTOR * clock_timeout_s)


def busiest(arrivals: Mapping[str, int], gap_s: float) -> tuple[str, int, bool]:
    """The input with the most arrivals, their count, and whether that is a flood.

    A flood: more than :data:`FLOOD_MAX_RATE_HZ` a second over ``gap_s`` [s], counting
    only the messages the executor delivered (it drops many more in a flood).
    """
    if not arrivals:
        return "", 0, False
    topic = max(arrivals, key=lambda t: arrivals[t])
    n = arrivals[topic]
    return topic, n, gap_s > 0.0 and n > FLOOD_MAX_RATE_HZ * gap_s


def period_lost(gap_s: float, period_s: float, mode: str, arrivals: Mapping[str, int]) -> str:
    """The fault reason for a control step ``gap_s`` [s, wall] overdue while in ``mode``.

    ``arrivals``: messages per input topic delivered since the last step. The busiest
    input is named either way: a starved executor delivers only a part of a flood, so
    one below the limit may still be the cause.
    """
    head = (
        f"control period lost: no control step for {gap_s:.2f} s (wall; the period is "
        f"{period_s * 1e3:g} ms) while in {mode}"
    )
    return f"{head}: {_why(arrivals, gap_s)}; zero current until ~/reset"


def period_degraded(
    steps: int, window_s: float, period_s: float, mode: str, arrivals: Mapping[str, int]
) -> str:
    """The fault reason for ``steps`` control steps in the last ``window_s`` [s, wall].

    ``arrivals``: messages per input topic delivered in that window.
    """
    head = (
        f"control period degraded: {steps} control steps in the last {window_s:g} s (wall) "
        f"where {window_s / period_s:.0f} are due (the period is {period_s * 1e3:g} ms) "
        f"while in {mode}"
    )
    return f"{head}: {_why(arrivals, window_s)}; zero current until ~/reset"


def degraded(steps: int, window_s: float, period_s: float) -> bool:
    """Fewer than :data:`DEGRADED_SHARE` of the steps due in ``window_s`` were made."""
    return steps < DEGRADED_SHARE * window_s / period_s


def _why(arrivals: Mapping[str, int], span_s: float) -> str:
    """What starves the loop: a flood on the busiest input, or an executor held up."""
    topic, n, flood = busiest(arrivals, span_s)
    counts = ", ".join(f"{t} {arrivals[t]}" for t in sorted(arrivals, key=lambda t: -arrivals[t]))
    if flood:
        return (
            f"flood on {topic}: {n} messages delivered in that time ({n / span_s:.0f}/s, "
            f"the limit is {FLOOD_MAX_RATE_HZ:g}/s), which starve the executor; "
            "its subscription is closed until ~/reset"
        )
    if n:
        return (
            f"the executor or the process is starved; the busiest input is {topic}, "
            f"{n} messages delivered in that time ({n / span_s:.0f}/s; all: {counts})"
        )
    return "the executor or the process is starved; no input was delivered in that time"


class PeriodWatch:
    """A daemon thread that calls ``on_lost(reason, flood_topic)`` when a step is overdue.

    Parameters
    ----------
    on_lost : callable(reason, topic)
        Called once per loss, from the watch thread, holding :attr:`lock`; ``topic`` is
        the flooding input ('' when none floods).
    arrivals : callable() -> mapping
        Messages received so far per input topic (running totals).
    clock : callable() -> float
        Wall time [s, monotonic] (a test may pass its own).
    on_held_up : callable(text) or None
        Called (holding :attr:`lock`) when the watch itself was held up while a step was
        overdue: the whole process was starved, which the watch does not judge, but says.
    """

    def __init__(
        self,
        on_lost: Callable[[str, str], None],
        arrivals: Callable[[], Mapping[str, int]],
        clock: Callable[[], float] = time.monotonic,
        on_held_up: Callable[[str], None] | None = None,
    ) -> None:
        #: The tick runs under it; the watch decides and acts under it.
        self.lock = threading.Lock()
        self._on_lost = on_lost
        self._on_held_up = on_held_up
        self._arrivals = arrivals
        self._clock = clock
        self._armed = False
        self._limit_s = LOST_MIN_S
        self._period_s = 0.01
        self._mode = ""
        self._step_s = 0.0  # wall time of the last step (or of the watch's restart)
        self._seen: dict[str, int] = {}  # arrivals at the last step
        self._count = True  # count the steps per wall second (wall time)
        self._armed_s = 0.0  # since when the steps have been watched without a break
        # (wall time, arrivals) of the steps in the last DEGRADED_WINDOW_S
        self._recent: deque[tuple[float, dict[str, int]]] = deque()
        self._looked_s = self._looked_prev_s = clock()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        #: the last exception of a look ('' if none): the watch never dies of one
        self.error = ""

    def start(self) -> None:
        """Start the thread (idempotent)."""
        if self._thread is None:
            self._thread = threading.Thread(target=self._run, name="period_watch", daemon=True)
            self._thread.start()

    def stop(self, timeout_s: float = 1.0) -> None:
        """Stop the thread and wait for it (idempotent)."""
        self._stop.set()
        if self._thread is not None:
            self._thread.join(timeout_s)
            self._thread = None

    def stepped(
        self, driving: bool, period_s: float, limit_s: float, mode: str, count: bool = True
    ) -> None:
        """One control step was made (call it holding :attr:`lock`).

        ``driving``: the step commands the drives (SMC/LQR), so the next one is watched
        for; ``limit_s`` from :func:`lost_after_s`; ``mode`` names the mode in a reason;
        ``count``: count the steps per wall second (wall time only: on sim time a
        simulator slower than real time spaces them).
        """
        now = self._clock()
        self._count = count
        if driving and not self._armed:
            self._armed_s = now
            self._recent.clear()
        self._armed = driving
        self._period_s, self._limit_s, self._mode = period_s, limit_s, mode
        self._step_s = now
        self._seen = dict(self._arrivals())
        self._recent.append((now, self._seen))
        while self._recent[0][0] < now - DEGRADED_WINDOW_S:
            self._recent.popleft()

    def disarm(self) -> None:
        """No step is due (the timer stopped); call it holding :attr:`lock`."""
        self._armed = False

    def _run(self) -> None:
        while not self._stop.wait(WATCH_PERIOD_S):
            try:
                self.check()
            except Exception as err:  # a watch must never die
                self.error = repr(err)

    def check(self) -> str:
        """Look now; return the reason given to ``on_lost`` ('' if none)."""
        now = self._clock()
        held_up = now - self._looked_s > LOST_MIN_S
        self._looked_prev_s, self._looked_s = self._looked_s, now
        if not self._armed:
            return ""
        with self.lock:
            if not self._armed or self._limit_s == math.inf:
                return ""
            if held_up:  # the process itself was paused: give the executor its chance
                gap_s = now - self._step_s
                if gap_s > self._limit_s and self._on_held_up is not None:
                    self._on_held_up(
                        f"no control step for {gap_s:.2f} s while in {self._mode}, but this "
                        f"watch was held up too ({now - self._looked_prev_s:.2f} s between "
                        "two looks): the whole process was starved (the machine), not only "
                        "its executor; no fault unless the steps stay away"
                    )
                self._step_s = self._armed_s = now
                self._recent.clear()
                return ""
            gap_s = now - self._step_s
            totals = self._arrivals()
            if gap_s > self._limit_s:
                since = {t: n - self._seen.get(t, 0) for t, n in totals.items()}
                topic, _, flood = busiest(since, gap_s)
                reason = period_lost(gap_s, self._period_s, self._mode, since)
            else:
                while self._recent and self._recent[0][0] < now - DEGRADED_WINDOW_S:
                    self._recent.popleft()
                steps = len(self._recent)
                if (
                    not self._count
                    or now - self._armed_s < DEGRADED_WINDOW_S
                    or not degraded(steps, DEGRADED_WINDOW_S, self._period_s)
                ):
                    return ""
                seen = self._recent[0][1] if self._recent else self._seen
                since = {t: n - seen.get(t, 0) for t, n in totals.items()}
                topic, _, flood = busiest(since, DEGRADED_WINDOW_S)
                reason = period_degraded(
                    steps, DEGRADED_WINDOW_S, self._period_s, self._mode, since
                )
            self._armed = False  # once per loss: the next driving step re-arms
            self._on_lost(reason, topic if flood else "")
            return reason
