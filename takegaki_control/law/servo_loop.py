"""One cycle of the servo node, ROS-free: :class:`ServoLoop`.

The node hands over a state's fields (stamp, names, positions, velocities)
and its clock; the loop checks the stamp, reads the state into the model's
joint order, steps the :class:`~takegaki_control.law.servo.Servo` and counts
the cycle (:class:`~takegaki_control.law.cycle_statistics.CycleStatistics`)
and its watchdog (:class:`~takegaki_control.law.servo_watchdog.ServoWatchdog`).
A state it cannot use is rejected with a reason and counted; nothing raises.

A task that reads the crank steps each state with the crank reading of the
same stamp (:class:`~takegaki_control.law.crank_pairing.CrankPairing`, issue
10): in lock-step the node offers the state to :meth:`ServoLoop.hold` first and
steps it when :meth:`ServoLoop.crank_reading` releases it; in real time the
latest reading is used and a stamp mismatch counted.
"""

import math
from typing import Any, Optional, Sequence

import numpy as np

from takegaki_control.errors import InputError
from takegaki_control.law.crank_pairing import CrankPairing
from takegaki_control.law.cycle_statistics import CycleStatistics
from takegaki_control.law.joint_state_input import JointStateReader
from takegaki_control.law.servo import Servo, ServoRecord
from takegaki_control.law.servo_watchdog import ServoWatchdog

#: Name of the crank's joint on ``crank/joint_states`` when it is not the component's.
CRANK_JOINT = 'crank'


class ServoLoop:
    """The servo, its input reader, counts and watchdog.

    Args:
        servo: The current :class:`~takegaki_control.law.servo.Servo`.
        joint_names: The model's joint names, in its order.
        watchdog_timeout_s: Longest age of the last valid state, s; 0 = off.
        max_stamp_lead_s: Longest lead of a stamp over the node clock, s; 0 = off.
        lockstep: Pair states and crank readings by exact stamp (hold a state until
            its reading comes); False: use the latest reading, count a mismatch.
    """

    def __init__(self, servo: Servo, joint_names: Sequence[str], watchdog_timeout_s: float,
                 max_stamp_lead_s: float, lockstep: bool = False) -> None:
        self.reader = JointStateReader(joint_names)
        self.pairing = CrankPairing(lockstep)
        self.statistics = CycleStatistics()
        self.watchdog = ServoWatchdog(watchdog_timeout_s)
        self.max_stamp_lead_s = max_stamp_lead_s
        self.measured: dict[str, float] = {}
        self.released: Any = None
        self.last_q: Optional[np.ndarray] = None
        self._q: Optional[np.ndarray] = None
        self.last_rejection: Optional[str] = None
        self.use(servo)

    def use(self, servo: Servo) -> None:
        """Make ``servo`` current (a rebuilt one: its reference starts from the next y)."""
        self.servo = servo
        self.needs = servo.task.needs_measurements
        self._measured_velocity = servo.config.velocity_source == 'measured'

    def step(self, t_s: float, stamp_ns: int, names: Sequence[str], position: Sequence[float],
             velocity: Sequence[float],
             clock_ns: int) -> Optional[tuple[np.ndarray, ServoRecord]]:
        """Step the servo with one state.

        Args:
            t_s: The state's stamp, s (servo time).
            stamp_ns: The same stamp, integer ns.
            names, position, velocity: The state's fields (any joint order).
            clock_ns: The node clock now, ns (for the stamp-lead check).

        Returns:
            (np.ndarray, ServoRecord) or None: The torque and the record, or None if
            the state was rejected (the reason is :attr:`last_rejection`, counted).
        """
        try:
            self._check_stamp_lead(stamp_ns, clock_ns)
            q, q_dot = self.reader.read(names, position, velocity, self._measured_velocity)
            measured = None
            if self.needs:
                measured = self.pairing.reading_for(stamp_ns)
                if measured is None:
                    raise InputError('crank/joint_states', None,
                                     f'no crank reading stamped {t_s!r} s for {list(self.needs)}'
                                     if self.pairing.lockstep else
                                     f'no reading yet for {list(self.needs)}')
            torque, record = self.servo.step(t_s, q, q_dot, measured)
        except InputError as error:
            self.reject(error.field, str(error))
            return None
        except Exception as error:  # noqa: B902 - the loop must survive anything
            self.reject('internal', f'{type(error).__name__}: {error}')
            return None
        self.statistics.count_step(record)
        self._q = q
        return torque, record

    def finish(self, record: ServoRecord, stamp_ns: int, clock_ns: int, compute_ns: int) -> bool:
        """Count the cycle of :meth:`step` as answered at ``clock_ns``.

        Args:
            record: The cycle's ``ServoRecord``.
            stamp_ns: The state's stamp, ns.
            clock_ns: The node clock at the answer, ns.
            compute_ns: Time from the state's arrival to the answer, ns.

        Returns:
            bool: True if the answer ends a watchdog trip.
        """
        self.last_q = self._q
        resumed = self.watchdog.valid_state(clock_ns, stamp_ns)
        self.statistics.count_cycle(record, clock_ns - stamp_ns, compute_ns)
        return resumed

    def reject(self, field: str, reason: str) -> None:
        """Count an input rejected for ``reason``; it becomes :attr:`last_rejection`."""
        self.statistics.count_rejection(field, reason)
        self.last_rejection = reason

    def _check_stamp_lead(self, stamp_ns: int, clock_ns: int) -> None:
        limit_s = self.max_stamp_lead_s
        if limit_s <= 0.0:
            return
        lead_s = (stamp_ns - clock_ns) * 1e-9
        if lead_s > limit_s:
            raise InputError('joint_states.header.stamp', stamp_ns * 1e-9,
                             f"{lead_s:.3f} s ahead of this node's clock (max_stamp_lead_s = "
                             f'{limit_s:g}); under use_sim_time, is /clock published?')

    def hold(self, stamp_ns: int, payload: Any) -> bool:
        """Lock-step: hold the state stamped ``stamp_ns`` until its crank reading comes.

        Args:
            stamp_ns: The state's stamp, ns.
            payload: Given back by :attr:`released` once the reading of that stamp came.

        Returns:
            bool: True if the state is held (do not step it now); False if it may
            step now (no crank, real time, or its reading is here). A held state
            superseded by this one (its reading never came) is rejected, counted.
        """
        if not self.needs:
            return False
        held, superseded = self.pairing.hold(stamp_ns, payload)
        if superseded is not None:
            self.reject('crank/joint_states.header.stamp',
                        'crank/joint_states: no reading stamped as the held state before the '
                        'next state; the held state is dropped')
        return held

    def crank_reading(self, names: Sequence[str], position: Sequence[float],
                      stamp_ns: Optional[int] = None) -> bool:
        """Take the crank readings the task needs from a ``crank/joint_states`` message.

        Each needed component is read from the joint of its name, else from
        :data:`CRANK_JOINT`, else from the only joint. If the reading completes
        the held state (:meth:`hold`), that state's payload becomes :attr:`released`.

        Args:
            names, position: The message's fields.
            stamp_ns: Its stamp, ns (None: unstamped, pairs with any state).

        Returns:
            bool: True if every needed reading was taken; False if one was
            rejected (counted, :attr:`last_rejection`).
        """
        self.released = None
        values: dict[str, float] = {}
        names = list(names)
        for component in self.needs:
            if component in names:
                index = names.index(component)
            elif CRANK_JOINT in names:
                index = names.index(CRANK_JOINT)
            elif len(names) == 1:
                index = 0
            else:
                self.reject('crank/joint_states.name',
                            f'crank/joint_states.name: no joint {component!r} or '
                            f'{CRANK_JOINT!r} (got {names})')
                return False
            if index >= len(position) or not math.isfinite(position[index]):
                self.reject('crank/joint_states.position',
                            'crank/joint_states.position: expected a finite reading for '
                            f'{names[index]!r}')
                return False
            values[component] = float(position[index])
        self.measured = values
        self.released = self.pairing.add(stamp_ns, values)
        return True

    def safe_command(self) -> Optional[np.ndarray]:
        """The watchdog's command: u = g(x_last) within the effort limits (zero task force).

        Returns:
            np.ndarray or None: Joint torques, or None before the first valid state.
        """
        if self.last_q is None:
            return None
        return self.servo.safe_torque(self.last_q)
