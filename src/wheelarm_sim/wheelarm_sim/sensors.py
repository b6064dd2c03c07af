"""Sensor models of the simulated robot: noise, gyro bias, encoder quantisation, latency, drops.

Pure: floats in, floats out, randomness only from the ``np.random.Generator``
passed in (seed it for a reproducible run). Every effect is a parameter of
:class:`SensorParams` and all are off by default (:meth:`SensorParams.off`), in
which case the models return their input unchanged and draw no random numbers,
so a run without sensor effects is exactly the noiseless one.

The sensors are those of the paper's robot (Section VI):

* an orientation IMU that gives the body pitch ``q1`` (InertiaCube3);
* a rate gyro that gives ``dq1`` (CRS03-04), with a constant bias;
* rotary encoders on the wheel and arm motors, quantised to counts per revolution.

Each sample may be delayed by a fixed latency (:class:`DelayLine`) and dropped
with a probability, independently per message.

:class:`SensorModel` is one run's chain as the simulator node uses it (message by
message); :class:`BatchSensorChain` is the same chain for N runs in the batched
closed loop, ending in the controller's estimate
(:class:`wheelarm_control.estimator.BatchEstimator`, the node's estimator on arrays).
A test runs both on the same draws.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, fields
from typing import Any, Generic, Self, TypeVar

import numpy as np
from numpy.typing import NDArray

from wheelarm_control.errors import ParamError
from wheelarm_control.estimator import BatchEstimator
from wheelarm_control.param_schema import check_keys, finite_float

__all__ = [
    "SENSOR_KEYS",
    "BatchSensorChain",
    "DelayLine",
    "SensorModel",
    "SensorParams",
    "quantize",
]

T = TypeVar("T")


@dataclass(frozen=True, slots=True)
class SensorParams:
    """Parameters of the sensor models, SI units; zero means off for each.

    Build with :meth:`from_mapping` (exactly :data:`SENSOR_KEYS`) or :meth:`off`.
    """

    imu_noise_std_rad: float = 0.0
    """Standard deviation of white noise on the IMU pitch [rad], >= 0."""
    gyro_noise_std_rad_s: float = 0.0
    """Standard deviation of white noise on the gyro rate [rad/s], >= 0."""
    gyro_bias_rad_s: float = 0.0
    """Constant bias added to the gyro rate [rad/s], any sign."""
    encoder_counts_per_rev: int = 0
    """Encoder resolution [counts/rev], >= 0; 0 = no quantisation."""
    imu_latency_s: float = 0.0
    """Delay from sampling to delivery of the IMU message [s], >= 0."""
    gyro_latency_s: float = 0.0
    """Delay from sampling to delivery of the gyro message [s], >= 0."""
    joint_latency_s: float = 0.0
    """Delay from sampling to delivery of the joint_states message [s], >= 0."""
    drop_probability: float = 0.0
    """Probability that a sensor message is lost, independently per message, in [0, 1)."""

    @classmethod
    def off(cls) -> Self:
        """All sensor effects off (ideal sensors)."""
        return cls()

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any]) -> Self:
        """Build validated sensor parameters from a mapping of :data:`SENSOR_KEYS`.

        Raises
        ------
        ParamError
            On an unknown or missing key, a non-number or a value out of range.
        """
        check_keys("sensors", values, SENSOR_KEYS)
        out: dict[str, Any] = {}
        for key in SENSOR_KEYS:
            v = finite_float("sensors", key, values[key])
            if key == "encoder_counts_per_rev":
                if int(v) != v or v < 0:
                    raise ParamError(f"sensors.{key} = {v!r}: must be an integer >= 0")
                out[key] = int(v)
            elif key == "gyro_bias_rad_s":
                out[key] = float(v)
            elif key == "drop_probability":
                if not 0.0 <= v < 1.0:
                    raise ParamError(f"sensors.{key} = {v!r}: must be in [0, 1)")
                out[key] = float(v)
            else:
                if v < 0.0:
                    raise ParamError(f"sensors.{key} = {v!r}: must be >= 0")
                out[key] = float(v)
        return cls(**out)

    def to_mapping(self) -> dict[str, Any]:
        """Return the mapping form (:data:`SENSOR_KEYS`)."""
        return {f.name: getattr(self, f.name) for f in fields(self)}


#: The keys of :class:`SensorParams` (and of the simulator's sensor parameters).
SENSOR_KEYS: tuple[str, ...] = tuple(f.name for f in fields(SensorParams))


def quantize(angle_rad: float, counts_per_rev: int) -> float:
    """Angle as an incremental encoder reports it: whole counts times the resolution.

    Parameters
    ----------
    angle_rad : float, rad
    counts_per_rev : int
        Counts per revolution; 0 returns the angle unchanged.

    Returns
    -------
    float, rad
        ``floor(angle / res) * res`` with ``res = 2 pi / counts_per_rev`` (the
        count changes when a line is crossed, as a counter does).
    """
    if counts_per_rev <= 0:
        return angle_rad
    res = 2.0 * math.pi / counts_per_rev
    return math.floor(angle_rad / res) * res


class SensorModel:
    """The sensor models of one run, drawing from one generator.

    Parameters
    ----------
    params : SensorParams
    rng : numpy.random.Generator
        The only source of randomness; draws happen only for effects that are on,
        in the order of the calls (deterministic for a deterministic caller).
    """

    __slots__ = ("_cpr", "_drop", "_gyro_bias", "_gyro_std", "_imu_std", "_rng", "params")

    def __init__(self, params: SensorParams, rng: np.random.Generator) -> None:
        self.params = params
        self._rng = rng
        self._imu_std = params.imu_noise_std_rad
        self._gyro_std = params.gyro_noise_std_rad_s
        self._gyro_bias = params.gyro_bias_rad_s
        self._cpr = params.encoder_counts_per_rev
        self._drop = params.drop_probability

    def imu_pitch(self, q1_rad: float) -> float:
        """Measured body pitch [rad]: q1 plus white noise."""
        if self._imu_std > 0.0:
            return q1_rad + self._imu_std * float(self._rng.standard_normal())
        return q1_rad

    def gyro_rate(self, dq1_rad_s: float) -> float:
        """Measured pitch rate [rad/s]: dq1 plus bias plus white noise."""
        out = dq1_rad_s + self._gyro_bias
        if self._gyro_std > 0.0:
            out += self._gyro_std * float(self._rng.standard_normal())
        return out

    def encoder(self, angle_rad: float) -> float:
        """Measured joint angle [rad]: quantised to the encoder's counts."""
        return quantize(angle_rad, self._cpr)

    def dropped(self) -> bool:
        """Whether the next message is lost (one draw per message when drops are on)."""
        if self._drop > 0.0:
            return float(self._rng.random()) < self._drop
        return False


class DelayLine(Generic[T]):
    """A FIFO that releases items a fixed latency after they were sampled.

    Times are integer nanoseconds so that lockstep runs are exact.

    Parameters
    ----------
    latency_ns : int
        >= 0. With 0, :meth:`pop_due` releases an item at the time it was pushed.
    """

    __slots__ = ("_items", "latency_ns")

    def __init__(self, latency_ns: int) -> None:
        if latency_ns < 0:
            raise ParamError(f"latency_ns = {latency_ns!r}: must be >= 0")
        self.latency_ns = int(latency_ns)
        self._items: deque[tuple[int, T]] = deque()

    def push(self, sample_time_ns: int, item: T) -> None:
        """Queue an item sampled at sample_time_ns [ns] (times must not decrease)."""
        self._items.append((sample_time_ns + self.latency_ns, item))

    def pop_due(self, now_ns: int) -> Iterator[T]:
        """Yield, in order, the items whose delivery time is <= now_ns [ns]."""
        items = self._items
        while items and items[0][0] <= now_ns:
            yield items.popleft()[1]

    def __len__(self) -> int:
        return len(self._items)

    def clear(self) -> None:
        """Forget every queued item."""
        self._items.clear()


class BatchSensorChain:
    """The sensor chain and the estimator of N runs, with pre-drawn noise.

    Per run i, ``rngs[i]`` draws, in this order: the IMU noise of every tick, the gyro
    noise of every tick, then the drop flags (tick, [imu, gyro, joints]); each only if
    its effect is on. The first messages always arrive.

    Parameters
    ----------
    p : SensorParams
    rngs : sequence of N numpy Generators
    n_ticks : int
        Control ticks of the run.
    dt_s : float
        Plant step [s]; latencies are rounded to whole steps.
    tau_s : float
        The estimator's velocity filter time constant [s] (0 = off).
    dq2_source : {"angle", "gyro"}
        As the estimator's (:func:`wheelarm_control.estimator.estimate`): dq2 from the
        difference quotient of q2, or of the wheel encoder reading plus dq1.
    q1_tau_s : float
        As the estimator's: > 0 takes q1 from a complementary filter of the IMU angle
        and the gyro rate [s]; 0 = the IMU's q1.
    """

    def __init__(
        self,
        p: SensorParams,
        rngs: Sequence[np.random.Generator],
        n_ticks: int,
        dt_s: float,
        tau_s: float,
        dq2_source: str = "angle",
        q1_tau_s: float = 0.0,
    ) -> None:
        n = len(rngs)
        self.est = BatchEstimator(n, tau_s, dq2_source, q1_tau_s)
        self.p = p
        shape = (n, n_ticks)
        imu = np.zeros(shape)
        gyro = np.zeros(shape)
        drops = np.zeros((n, n_ticks, 3), dtype=bool)
        for i, g in enumerate(rngs):  # fixed draw order per run
            if p.imu_noise_std_rad > 0.0:
                imu[i] = p.imu_noise_std_rad * g.standard_normal(n_ticks)
            if p.gyro_noise_std_rad_s > 0.0:
                gyro[i] = p.gyro_noise_std_rad_s * g.standard_normal(n_ticks)
            if p.drop_probability > 0.0:
                drops[i] = g.random((n_ticks, 3)) < p.drop_probability
        drops[:, 0] = False  # the first messages arrive
        self.imu, self.gyro, self.drops = imu, gyro, drops
        self.lat = tuple(
            round(v / dt_s) for v in (p.imu_latency_s, p.gyro_latency_s, p.joint_latency_s)
        )
        self.depth = max(self.lat) + 1
        self.hist = np.empty((self.depth, n, 6))
        self.res = 2.0 * math.pi / p.encoder_counts_per_rev if p.encoder_counts_per_rev else 0.0
        self.held = np.zeros((n, 4))  # q1, dq1, wheel encoder (q2 - q1), arm encoder (q3)

    def observe(self, i_step: int, x_true: NDArray[np.float64]) -> None:
        """Keep the true state (N, 6) of plant step i_step (for the latencies)."""
        self.hist[i_step % self.depth] = x_true

    def measure(self, k: int, t_s: float, i_step: int) -> NDArray[np.float64]:
        """The controller's estimate x (N, 6) at tick k (time t_s, plant step i_step).

        As the simulator node and the controller's tick do it: the wheel encoder reads
        the wheel relative to the body (q2 - q1) and the estimate adds the measured q1;
        a dropped message holds the last value; dq2, dq3 are difference quotients over
        the joint samples' times, filtered with tau_s.
        """
        p = self.p
        d = self.drops[:, k]
        src = [self.hist[max(i_step - lat, 0) % self.depth] for lat in self.lat]
        q1 = src[0][:, 0] + self.imu[:, k]
        dq1 = src[1][:, 3] + p.gyro_bias_rad_s + self.gyro[:, k]
        enc = np.stack([src[2][:, 1] - src[2][:, 0], src[2][:, 2]], axis=-1)
        if self.res > 0.0:
            enc = np.floor(enc / self.res) * self.res
        h = self.held
        h[~d[:, 0], 0] = q1[~d[:, 0]]
        h[~d[:, 1], 1] = dq1[~d[:, 1]]
        new = ~d[:, 2]
        h[new, 2:] = enc[new]
        t_sample = t_s - p.joint_latency_s  # the joint message's stamp
        return self.est.estimate(h[:, 0], h[:, 1], h[:, 2], h[:, 3], new, t_sample)
