"""The ROS_DOMAIN_ID of a run: in 0-101, held for the run's whole length.

A run holds its domain through ``domain_coordinator`` (a TCP port 32768 +
domain bound, released when the process exits however it exits), so runs
started at once take different domains; an explicit ``domain_id`` another run
holds is refused.
"""

import contextlib
import threading

import domain_coordinator
from takegaki_control.errors import ConfigError

#: ``ROS_DOMAIN_ID`` values a run accepts: what the ROS 2 documentation advises on Linux
#: (above ~101 the middleware's ports fall into the kernel's ephemeral port range, where a
#: port taken by another socket delays discovery; Fast DDS refuses domains above 232).
DOMAIN_ID_RANGE = range(0, 102)
#: Domains a run picks from when it is given none: the first one no other run holds.
DOMAIN_ID_POOL = range(79, 102)


def check_domain_id(domain_id, field='domain_id'):
    """Return ``domain_id`` as an int if it is in :data:`DOMAIN_ID_RANGE` (0-101).

    Raises:
        ConfigError: naming ``field``, for anything else.
    """
    if isinstance(domain_id, bool) or not isinstance(domain_id, int) \
            or domain_id not in DOMAIN_ID_RANGE:
        raise ConfigError(field, domain_id,
                          f'expected a whole number {DOMAIN_ID_RANGE.start}-'
                          f'{DOMAIN_ID_RANGE.stop - 1} (above 101 the DDS ports fall into '
                          "Linux's ephemeral port range)")
    return domain_id


#: Domains this process holds (a comparison run reuses its main run's).
_held_domains = set()
_held_lock = threading.Lock()


class _NoneFree(Exception):
    """Every candidate domain is held."""


def _first_free(candidates):
    """A ``domain_coordinator`` selector: the next candidate this process does not hold."""
    candidates = iter(candidates)

    def select():
        with _held_lock:
            for candidate in candidates:
                if candidate not in _held_domains:
                    return candidate
        raise _NoneFree()
    return select


@contextlib.contextmanager
def reserved_domain(domain_id=None):
    """Hold a ``ROS_DOMAIN_ID`` for this process while the context lasts; yield it.

    ``domain_coordinator`` holds domain d by binding TCP port 32768 + d: no other
    process of the same network namespace (whose loopback carries the run's
    localhost discovery) can hold it until this one releases it or exits.

    Args:
        domain_id: The domain to hold (0-101), or None for the first free one of
            :data:`DOMAIN_ID_POOL`. One this process already holds is yielded as is.

    Raises:
        ConfigError: ``domain_id`` is out of range or held by another process, or
            every domain of the pool is.
    """
    if domain_id is not None:
        domain_id = check_domain_id(domain_id)
        with _held_lock:
            nested = domain_id in _held_domains
        if nested:
            yield domain_id
            return
    candidates = DOMAIN_ID_POOL if domain_id is None else [domain_id]
    reservation = domain_coordinator.domain_id(_first_free(candidates))
    try:
        held = reservation.__enter__()
    except (_NoneFree, RuntimeError):
        if domain_id is not None:
            raise ConfigError('domain_id', domain_id, 'held by another run on this machine '
                              '(choose another, or leave it out for a free one)') from None
        raise ConfigError('domain_id', None,
                          f'every domain {DOMAIN_ID_POOL.start}-{DOMAIN_ID_POOL.stop - 1} is '
                          'held by another run on this machine; pass a free one') from None
    with _held_lock:
        _held_domains.add(held)
    try:
        yield held
    finally:
        with _held_lock:
            _held_domains.discard(held)
        # Closed as on a normal exit whatever the body raised: domain_coordinator would
        # take an OSError of the body for a busy port and try the next domain.
        reservation.__exit__(None, None, None)
