"""Real-time settings of a node process: SCHED_FIFO, a CPU wake-up latency bound, CPU pinning.

A 1 kHz loop shares two cores with the other nodes, the recorder and the
DDS threads of each. Three things delay its ticks and answers:

- the scheduler: a thread that wakes waits behind the other runnable
  threads now and then. Under ``SCHED_FIFO`` it preempts every normal
  thread at once. ``realtime_priority`` (1-99, 0 = the default scheduler)
  asks for it, as ros2_control's ``thread_priority`` does: every thread the
  process has (rclpy's executor, the DDS threads) takes it, and threads
  started later (e.g. the EventsExecutor's timer thread) inherit it.
- idle CPUs: a CPU that went idle between two cycles first has to leave its
  idle state (on a virtual machine: the host has to run the halted vCPU
  again). ``cpu_dma_latency_us`` (>= 0; -1 = none) holds a PM QoS request
  on ``/dev/cpu_dma_latency`` while the node runs, as ``cyclictest`` and
  tuned's latency-performance profile do: idle CPUs only enter states that
  wake within that many microseconds (0: they poll, which costs power). The
  request is the whole machine's and ends when the process does.
- moving between CPUs: a process the scheduler wakes on another CPU than
  last time starts with cold caches (on a virtual machine the move itself
  is costly too). ``cpu_affinity`` (CPU numbers; [] = any CPU) pins every
  thread of the process to those CPUs, as ros2_control's ``cpu_affinity``
  does; threads started later inherit it.

Where the process may not (no ``CAP_SYS_NICE`` and ``ulimit -r`` below the
priority; no write access to ``/dev/cpu_dma_latency``; a CPU outside the
process's allowed set) the node says why and runs without. ROS-free: only
:mod:`os`.
"""

import numbers
import os
import struct

from takegaki_control.errors import ConfigError, ConfigTypeError
from takegaki_control.validation import integer

#: The highest SCHED_FIFO priority on Linux.
MAX_REALTIME_PRIORITY = 99
#: The largest CPU wake-up latency a request may name, us (1 s).
MAX_CPU_LATENCY_US = 1000000
#: What real-time runs (``takegaki run --realtime``) give the bridge and the servo: the
#: priority is ros2_control's default ``thread_priority``; idle CPUs poll. The recorder
#: keeps the default scheduler.
REALTIME_PRIORITY = 50
REALTIME_CPU_LATENCY_US = 0
PM_QOS_DEVICE = '/dev/cpu_dma_latency'

#: The node parameters (read at start-up): name -> their declaration.
PARAMETERS = {
    'realtime_priority': {
        'type': 'integer', 'default': 0, 'units': '', 'minimum': 0,
        'maximum': MAX_REALTIME_PRIORITY,
        'description': 'SCHED_FIFO priority of every thread of the node process, 1-99 (Linux; '
        'needs CAP_SYS_NICE or ulimit -r >= it, else a warning and the default scheduler); '
        '0 = the default scheduler'},
    'cpu_dma_latency_us': {
        'type': 'integer', 'default': -1, 'units': 'us', 'minimum': -1,
        'maximum': MAX_CPU_LATENCY_US,
        'description': 'while the node runs, hold a PM QoS request on /dev/cpu_dma_latency: '
        'idle CPUs wake within this many us (0: they poll; needs write access, else a '
        'warning); -1 = no request'},
    'cpu_affinity': {
        'type': 'integer_array', 'default': [], 'units': '', 'minimum': 0, 'maximum': None,
        'description': 'pin every thread of the node process to these CPUs (Linux CPU numbers, '
        'as taskset -c; one number is one CPU; a CPU outside the allowed set gives a warning '
        'and no pinning); [] = any CPU'},
}


def realtime_priority(value, field='realtime_priority'):
    """Validate a ``realtime_priority`` value.

    Returns:
        int: The priority, 0-99.

    Raises:
        ConfigError, ConfigTypeError: Naming ``field``.
    """
    priority = integer(field, value, 0)
    if priority > MAX_REALTIME_PRIORITY:
        raise ConfigError(field, value, f'expected 0-{MAX_REALTIME_PRIORITY} (SCHED_FIFO '
                                        'priorities; 0 = the default scheduler)')
    return priority


def cpu_dma_latency(value, field='cpu_dma_latency_us'):
    """Validate a ``cpu_dma_latency_us`` value.

    Returns:
        int: The bound, us (-1: no request).

    Raises:
        ConfigError, ConfigTypeError: Naming ``field``.
    """
    latency_us = integer(field, value, -1)
    if latency_us > MAX_CPU_LATENCY_US:
        raise ConfigError(field, value, f'expected -1 (no request) to {MAX_CPU_LATENCY_US} us')
    return latency_us


def cpu_affinity(value, field='cpu_affinity'):
    """Validate a ``cpu_affinity`` value: CPU numbers, or one number.

    Returns:
        list: The distinct CPU numbers, ascending ([] = any CPU).

    Raises:
        ConfigError, ConfigTypeError: Naming ``field``.
    """
    entries = [value] if isinstance(value, numbers.Integral) and not isinstance(value, bool) \
        else value
    if isinstance(entries, (str, bytes, dict)) or not hasattr(entries, '__iter__'):
        raise ConfigTypeError(field, value, 'a list of CPU numbers (integers)')
    entries = list(entries)
    for entry in entries:
        if isinstance(entry, bool) or not isinstance(entry, numbers.Integral):
            raise ConfigTypeError(field, entries, 'a list of CPU numbers (integers)')
        if entry < 0:
            raise ConfigError(field, entries, 'entries must be CPU numbers >= 0')
    return sorted({int(entry) for entry in entries})


def use_cpu_affinity(cpus):
    """Pin every thread of this process to ``cpus``.

    Args:
        cpus: CPU numbers ([] does nothing).

    Returns:
        str or None: None if done (or ``cpus`` is empty), else why not, in one
        line; the threads then keep the CPUs they had.
    """
    if not cpus:
        return None
    if not hasattr(os, 'sched_setaffinity') or not os.path.isdir('/proc/self/task'):
        return 'CPU pinning needs Linux'
    allowed = os.sched_getaffinity(0)
    outside = sorted(set(cpus) - allowed)
    if outside:
        return (f'CPU(s) {outside} not available to this process (it may run on '
                f'{sorted(allowed)}): running on any CPU')

    def pin(thread_id):
        mask = os.sched_getaffinity(thread_id)
        os.sched_setaffinity(thread_id, cpus)
        return mask
    error = _on_every_thread(pin, os.sched_setaffinity, OSError)
    if error is not None:
        return f'cannot pin to CPU(s) {sorted(cpus)} ({error.strerror}): running on any CPU'
    return None


def use_realtime_priority(priority):
    """Put every thread of this process under SCHED_FIFO at ``priority``.

    Args:
        priority: 1-99 (0 does nothing).

    Returns:
        str or None: None if done (or ``priority`` is 0), else why not, in one
        line; the process then keeps the default scheduler.
    """
    if priority == 0:
        return None
    if not hasattr(os, 'sched_setscheduler') or not os.path.isdir('/proc/self/task'):
        return 'SCHED_FIFO needs Linux'
    param = os.sched_param(priority)
    error = _on_every_thread(
        lambda thread_id: os.sched_setscheduler(thread_id, os.SCHED_FIFO, param),
        lambda thread_id, _: os.sched_setscheduler(thread_id, os.SCHED_OTHER, os.sched_param(0)),
        PermissionError)
    if error is not None:
        return (f'SCHED_FIFO priority {priority} not permitted (needs CAP_SYS_NICE, or '
                f'ulimit -r >= {priority}; it is {_rtprio_limit()}): running on the default '
                'scheduler')
    return None


def _on_every_thread(change, undo, errors):
    """``change(thread_id)`` on every thread of this process, all or nothing.

    Args:
        change: Changes one thread; returns what ``undo`` needs to put it back.
        undo: ``undo(thread_id, returned)`` puts a changed thread back.
        errors: The exception type(s) that stop the change.

    Returns:
        The exception that stopped it (every thread already changed put back),
        or None. A thread that ends meanwhile is skipped.
    """
    changed = []
    try:
        for thread_id in map(int, os.listdir('/proc/self/task')):
            try:
                changed.append((thread_id, change(thread_id)))
            except ProcessLookupError:
                continue
    except errors as error:
        for thread_id, returned in changed:
            try:
                undo(thread_id, returned)
            except OSError:
                pass
        return error
    return None


def _rtprio_limit():
    import resource
    soft, _ = resource.getrlimit(resource.RLIMIT_RTPRIO)
    return 'unlimited' if soft == resource.RLIM_INFINITY else soft


def request_cpu_latency(latency_us, device=PM_QOS_DEVICE):
    """Hold a PM QoS CPU wake-up latency request of ``latency_us``.

    Args:
        latency_us: The bound, us (-1 does nothing).
        device: The PM QoS device (a test's file).

    Returns:
        tuple: (fd, None) with the open request (it holds until the fd is closed
        or the process ends), (None, None) for -1, or (None, why not).
    """
    if latency_us < 0:
        return None, None
    try:
        fd = os.open(device, os.O_WRONLY)
    except OSError as error:
        return None, (f'cannot open {device} ({error.strerror}): idle CPUs keep their '
                      'usual wake-up latency')
    try:
        os.write(fd, struct.pack('=i', latency_us))
    except OSError as error:
        os.close(fd)
        return None, f'cannot write {device} ({error.strerror})'
    return fd, None
