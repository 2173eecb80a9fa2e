"""What the paced simulator nodes share (sim_node, swivel_rig_node).

The pacing (:class:`Pacer`), the start hold, /clock, simulated-time stamps and the sensor
noise, with the one declaration of their parameters (``pacing_declarations``;
``PACING_SPECS`` holds the ranges, which ``caster-bench rig`` checks too).

Importable without rclpy (the command line reads ``PACING_SPECS`` before any ROS import):
the ROS imports are inside the functions that need them.
"""

from __future__ import annotations

import time
from typing import Any, Mapping

import numpy as np

from caster_sim.physics.params import ParamSpec

TICK_S = 0.01          # wall time between chunks
MIN_CHUNK_CAP = 200    # a catch-up chunk holds at most max(this, 2 ticks' worth) samples
NOISE_SEED_MAX = 2**31 - 1

PACING_SPECS = {
    'real_time_factor': ParamSpec(
        '1', 'simulated seconds per wall-clock second (1.0 = real time)', 0.0, 100.0,
        low_open=True),
    'accel_noise_std': ParamSpec(
        'm/s^2', 'std of Gaussian noise added to linear_acceleration (0 = exact '
        'simulation); its square is the covariance diagonal', 0.0, 100.0),
    'gyro_noise_std': ParamSpec(
        'rad/s', 'std of Gaussian noise added to angular_velocity (0 = exact simulation); '
        'its square is the covariance diagonal', 0.0, 10.0),
}


def pacing_declarations() -> list:
    """Return the Decls of real_time_factor, publish_clock and the noise, alike for both nodes.

    The noise parameters are accel_noise_std, gyro_noise_std and noise_seed.
    """
    from caster_sim.ros.ros_params import Decl, bool_descriptor, int_descriptor, \
        spec_descriptor
    decls = [Decl(name, 1.0 if name == 'real_time_factor' else 0.0, spec_descriptor(spec),
                  spec.check) for name, spec in PACING_SPECS.items()]
    return decls[:1] + [
        Decl('publish_clock', True, bool_descriptor(
            'publish simulated time on /clock (for use_sim_time in the other nodes)'))
    ] + decls[1:] + [
        Decl('noise_seed', 0, int_descriptor(
            'seed of the noise generators (same seed, same noise on every sample; a change '
            'restarts them)', '1', 0, NOISE_SEED_MAX)),
    ]


def chunk_samples(budget: float, rtf: float, rate: int) -> int:
    """Return the samples to publish this tick: all owed, at most a catch-up chunk."""
    return min(int(budget), max(MIN_CHUNK_CAP, int(2 * rtf * rate * TICK_S)))


class Pacer:
    """The samples a simulator owes to the wall clock at ``rtf`` x real time.

    Each :meth:`owed` adds ``rtf`` x the wall time elapsed since the last call, in samples
    of ``rate`` per simulated second; the fractional rest is carried over, so no sample is
    skipped and none is added. While the simulator holds (start hold, diverged, waiting for
    a command), :meth:`hold` lets the wall time pass without owing for it.
    """

    def __init__(self, rtf: float, rate: int):
        self.rtf, self.rate = float(rtf), int(rate)
        self.restart()

    def restart(self, rate: int | None = None) -> None:
        """Nothing owed from now on (a new rate, a reset)."""
        self.rate = self.rate if rate is None else int(rate)
        self.budget = 0.0                       # samples owed (fractional)
        self._wall = time.monotonic()

    def hold(self) -> None:
        """Let the wall time up to now pass unowed (the simulator was held)."""
        self._wall = time.monotonic()

    def owed(self) -> float:
        """Return the samples owed now (fractional)."""
        wall = time.monotonic()
        self.budget += (wall - self._wall) * self.rtf * self.rate
        self._wall = wall
        return self.budget

    def chunk(self) -> int:
        """Return the samples to publish this tick (:func:`chunk_samples` of what is owed)."""
        return chunk_samples(self.owed(), self.rtf, self.rate)

    def spent(self, n: int) -> None:
        """``n`` samples were published."""
        self.budget -= n

    def cap(self, samples: float) -> None:
        """Owe at most ``samples``: a loop that waited must not run its wait off in a burst."""
        self.budget = min(self.budget, samples)

    @property
    def lag_s(self) -> float:
        """Wall time the simulator is behind its pacing [s]."""
        return self.budget / (self.rtf * self.rate)


def stamp(t: float):
    """Return the ``builtin_interfaces/Time`` of ``t`` [s], rounded to the nanosecond."""
    from builtin_interfaces.msg import Time
    ns = int(round(t * 1e9))
    return Time(sec=ns // 1_000_000_000, nanosec=ns % 1_000_000_000)


def stamps(t: np.ndarray) -> list[np.ndarray]:
    """Return the columns [sec, nanosec] of times t [s], rounded to the nanosecond.

    As CdrTemplate.encode takes them.
    """
    ns = np.rint(np.asarray(t) * 1e9).astype(np.int64)
    return [ns // 1_000_000_000, ns % 1_000_000_000]


class SensorNoise:
    """Gaussian noise on the accelerometer and gyro, one stream per sensor in sample order.

    The noise of a sample depends on the seed and the sample's index only, not on how the
    pacing chunked them.
    """

    def __init__(self, values: Mapping[str, Any]):
        self.configure(values)

    def configure(self, values: Mapping[str, Any], reseed: bool = True) -> None:
        """Take the noise levels from ``values``; reseed from noise_seed if ``reseed``."""
        self.accel_std = float(values['accel_noise_std'])
        self.gyro_std = float(values['gyro_noise_std'])
        if reseed or not hasattr(self, '_rng_acc'):
            seed = int(values['noise_seed'])
            self._rng_acc = np.random.default_rng([seed, 0])
            self._rng_gyro = np.random.default_rng([seed, 1])

    @property
    def active(self) -> bool:
        """True when either sensor has noise."""
        return self.accel_std > 0.0 or self.gyro_std > 0.0

    def add(self, acc: np.ndarray, gyro: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``acc``, ``gyro`` (n, 3) with the noise of their next n samples added."""
        n = len(acc)
        if self.accel_std > 0.0:
            acc = acc + self._rng_acc.standard_normal((n, 3)) * self.accel_std
        if self.gyro_std > 0.0:
            gyro = gyro + self._rng_gyro.standard_normal((n, 3)) * self.gyro_std
        return acc, gyro


class StartHold:
    """Holds the start until ``publisher`` has ``count`` subscribers (0: no hold)."""

    def __init__(self, node, publisher, topic: str, count: int):
        self._node, self._pub, self._topic, self.count = node, publisher, topic, int(count)

    def holding(self) -> bool:
        """Return True while the start is held: fewer than ``count`` subscribers matched.

        Logs once when they are all there, and holds no more after that.
        """
        if self.count <= 0:
            return False
        if self._pub.get_subscription_count() < self.count:
            return True
        self._node.get_logger().info(f'{self.count} subscriber(s) on {self._topic}: starting')
        self.count = 0
        return False


class ClockPublisher:
    """``/clock`` of a simulator node (contract name and QoS)."""

    def __init__(self, node):
        from rosgraph_msgs.msg import Clock as ClockMsg

        from caster_sim.ros.contract import CLOCK_QOS, CLOCK_TOPIC
        self.publisher = node.create_publisher(ClockMsg, CLOCK_TOPIC, CLOCK_QOS)
        self._msg = ClockMsg()

    def publish(self, t: float) -> None:
        """Publish simulated time ``t`` [s] on /clock."""
        self._msg.clock = stamp(t)
        self.publisher.publish(self._msg)
