"""QoS profiles as rosbag2 (Jazzy, metadata version 9) records them.

rosbag2 stores the QoS offered by a topic's publishers twice: in
``metadata.yaml`` (``offered_qos_profiles``, a YAML sequence of maps in
version 9) and in the MCAP channel metadata (``offered_qos_profiles``, the same
sequence dumped to a YAML string). Policies are written by name
(``keep_last``, ``reliable``, ...) and durations as ``{sec, nsec}``; an
infinite duration is ``RMW_DURATION_INFINITE`` = 9223372036 s 854775807 ns.
"""

import dataclasses

from takegaki_control.errors import ConfigError, ConfigTypeError
import yaml

#: ``RMW_DURATION_INFINITE`` in nanoseconds (2**63 - 1).
DURATION_INFINITE_NS = 9223372036854775807

HISTORY_POLICIES = ('system_default', 'keep_last', 'keep_all', 'unknown')
RELIABILITY_POLICIES = ('system_default', 'reliable', 'best_effort', 'unknown',
                        'best_available')
DURABILITY_POLICIES = ('system_default', 'transient_local', 'volatile', 'unknown',
                       'best_available')
LIVELINESS_POLICIES = ('system_default', 'automatic', 'manual_by_topic', 'unknown',
                       'best_available')

_DURATION_FIELDS = ('deadline_ns', 'lifespan_ns', 'liveliness_lease_duration_ns')


@dataclasses.dataclass(frozen=True)
class QosProfile:
    """A QoS profile in rosbag2's terms.

    Attributes:
        history: ``keep_last`` | ``keep_all`` | ``system_default`` | ``unknown``.
        depth: History depth (messages); rosbag2 records 0 when unknown.
        reliability: ``reliable`` | ``best_effort`` | ``system_default`` | ...
        durability: ``volatile`` | ``transient_local`` | ``system_default`` | ...
        deadline_ns: Deadline period (ns); ``DURATION_INFINITE_NS`` if none.
        lifespan_ns: Message lifespan (ns); ``DURATION_INFINITE_NS`` if none.
        liveliness: ``automatic`` | ``manual_by_topic`` | ``system_default`` | ...
        liveliness_lease_duration_ns: Lease duration (ns).
        avoid_ros_namespace_conventions: As in ``rmw_qos_profile_t``.
    """

    history: str = 'keep_last'
    depth: int = 10
    reliability: str = 'reliable'
    durability: str = 'volatile'
    deadline_ns: int = DURATION_INFINITE_NS
    lifespan_ns: int = DURATION_INFINITE_NS
    liveliness: str = 'automatic'
    liveliness_lease_duration_ns: int = DURATION_INFINITE_NS
    avoid_ros_namespace_conventions: bool = False

    def __post_init__(self):
        """Validate every policy name and duration."""
        for field, allowed in (('history', HISTORY_POLICIES),
                               ('reliability', RELIABILITY_POLICIES),
                               ('durability', DURABILITY_POLICIES),
                               ('liveliness', LIVELINESS_POLICIES)):
            value = getattr(self, field)
            if value not in allowed:
                raise ConfigError(f'qos.{field}', value, f'expected one of {allowed}')
        if isinstance(self.depth, bool) or not isinstance(self.depth, int):
            raise ConfigTypeError('qos.depth', self.depth, 'int')
        if self.depth < 0:
            raise ConfigError('qos.depth', self.depth, 'expected a depth >= 0')
        for field in _DURATION_FIELDS:
            value = getattr(self, field)
            if isinstance(value, bool) or not isinstance(value, int):
                raise ConfigTypeError(f'qos.{field}', value, 'int nanoseconds')
            if not 0 <= value <= DURATION_INFINITE_NS:
                raise ConfigError(f'qos.{field}', value,
                                  f'expected 0 <= ns <= {DURATION_INFINITE_NS}')
        if not isinstance(self.avoid_ros_namespace_conventions, bool):
            raise ConfigTypeError('qos.avoid_ros_namespace_conventions',
                                  self.avoid_ros_namespace_conventions, 'bool')

    def to_dict(self):
        """Return the profile as rosbag2 version 9 writes it (plain dict, key order kept)."""
        return {
            'history': self.history,
            'depth': self.depth,
            'reliability': self.reliability,
            'durability': self.durability,
            'deadline': _duration_dict(self.deadline_ns),
            'lifespan': _duration_dict(self.lifespan_ns),
            'liveliness': self.liveliness,
            'liveliness_lease_duration': _duration_dict(self.liveliness_lease_duration_ns),
            'avoid_ros_namespace_conventions': self.avoid_ros_namespace_conventions,
        }

    @classmethod
    def from_dict(cls, data):
        """Build a profile from a rosbag2 QoS map (version 9 names or version <= 8 ints).

        Args:
            data: A map with the keys of :meth:`to_dict`; missing keys take defaults.

        Returns:
            The profile.

        Raises:
            ConfigError: unknown policy or malformed duration.
        """
        if not isinstance(data, dict):
            raise ConfigTypeError('qos', data, 'mapping')
        kwargs = {}
        for field in ('history', 'reliability', 'durability', 'liveliness'):
            if field in data:
                kwargs[field] = _policy_name(field, data[field])
        if 'depth' in data:
            kwargs['depth'] = data['depth']
        for key in ('deadline', 'lifespan', 'liveliness_lease_duration'):
            if key in data:
                kwargs[key + '_ns'] = _duration_ns(key, data[key])
        if 'avoid_ros_namespace_conventions' in data:
            kwargs['avoid_ros_namespace_conventions'] = data['avoid_ros_namespace_conventions']
        return cls(**kwargs)

    @classmethod
    def from_rclpy(cls, profile):
        """Convert an ``rclpy.qos.QoSProfile`` (duck-typed; rclpy is not imported).

        Args:
            profile: Object with rclpy's QoS attributes (enum policies with ``.name``,
                ``rclpy.duration.Duration`` durations), e.g. from
                ``node.get_publishers_info_by_topic(topic)[i].qos_profile``.

        Returns:
            The profile.
        """
        def name(policy):
            return getattr(policy, 'name', str(policy)).lower()

        def nanoseconds(duration):
            ns = int(getattr(duration, 'nanoseconds', duration))
            return DURATION_INFINITE_NS if ns < 0 or ns > DURATION_INFINITE_NS else ns

        return cls(
            history=name(profile.history),
            depth=int(profile.depth),
            reliability=name(profile.reliability),
            durability=name(profile.durability),
            deadline_ns=nanoseconds(profile.deadline),
            lifespan_ns=nanoseconds(profile.lifespan),
            liveliness=name(profile.liveliness),
            liveliness_lease_duration_ns=nanoseconds(profile.liveliness_lease_duration),
            avoid_ros_namespace_conventions=bool(profile.avoid_ros_namespace_conventions),
        )


def _duration_dict(ns):
    return {'sec': ns // 1_000_000_000, 'nsec': ns % 1_000_000_000}


def _duration_ns(field, value):
    if not isinstance(value, dict) or 'sec' not in value or 'nsec' not in value:
        raise ConfigError(f'qos.{field}', value, 'expected a map with sec and nsec')
    ns = int(value['sec']) * 1_000_000_000 + int(value['nsec'])
    # Foxy-era "infinite" values, as rosbag2 translates them on read.
    if ns > DURATION_INFINITE_NS or (value['sec'], value['nsec']) in (
            (0x7FFFFFFF, 0xFFFFFFFF), (0x7FFFFFFF, 0x7FFFFFFF)):
        ns = DURATION_INFINITE_NS
    return ns


def _policy_name(field, value):
    if isinstance(value, bool):
        raise ConfigTypeError(f'qos.{field}', value, 'policy name or number')
    if isinstance(value, int):
        # Version <= 8 bags store the rmw enum value.
        if 0 <= value < len(_RMW_ENUM_ORDER[field]):
            return _RMW_ENUM_ORDER[field][value]
        raise ConfigError(f'qos.{field}', value, 'unknown rmw policy number')
    return str(value)


# rmw enum values (rmw/types.h): the index is the value (liveliness 2 is the
# deprecated manual_by_node, read as unknown).
_RMW_ENUM_ORDER = {
    'history': ('system_default', 'keep_last', 'keep_all', 'unknown'),
    'reliability': ('system_default', 'reliable', 'best_effort', 'unknown', 'best_available'),
    'durability': ('system_default', 'transient_local', 'volatile', 'unknown', 'best_available'),
    'liveliness': ('system_default', 'automatic', 'unknown', 'manual_by_topic', 'unknown',
                   'best_available'),
}


def _emit_profile(profile, indent):
    """Emit one profile as a yaml-cpp block sequence item at ``indent`` spaces."""
    pad = ' ' * indent
    d = profile.to_dict()
    lines = [f'{pad}- history: {d["history"]}']
    inner = pad + '  '
    lines.append(f'{inner}depth: {d["depth"]}')
    lines.append(f'{inner}reliability: {d["reliability"]}')
    lines.append(f'{inner}durability: {d["durability"]}')
    for key in ('deadline', 'lifespan'):
        lines.append(f'{inner}{key}:')
        lines.append(f'{inner}  sec: {d[key]["sec"]}')
        lines.append(f'{inner}  nsec: {d[key]["nsec"]}')
    lines.append(f'{inner}liveliness: {d["liveliness"]}')
    lines.append(f'{inner}liveliness_lease_duration:')
    lines.append(f'{inner}  sec: {d["liveliness_lease_duration"]["sec"]}')
    lines.append(f'{inner}  nsec: {d["liveliness_lease_duration"]["nsec"]}')
    lines.append(f'{inner}avoid_ros_namespace_conventions: '
                 f'{"true" if d["avoid_ros_namespace_conventions"] else "false"}')
    return lines


def qos_profiles_yaml_lines(profiles, indent=0):
    """Return the YAML lines of a profile sequence, formatted like yaml-cpp does.

    Args:
        profiles: Iterable of :class:`QosProfile`.
        indent: Spaces before each ``-``.

    Returns:
        List of lines (no newlines); ``['<pad>[]']`` style is left to the caller
        for an empty sequence.
    """
    lines = []
    for profile in profiles:
        lines.extend(_emit_profile(profile, indent))
    return lines


def offered_qos_profiles_string(profiles):
    """Return the ``offered_qos_profiles`` channel-metadata string of an MCAP channel.

    This is what rosbag2 Jazzy's ``serialize_rclcpp_qos_vector`` produces
    (``YAML::Dump`` of a version 9 sequence): block style, no trailing newline;
    an empty sequence dumps as ``[]``.

    Args:
        profiles: A :class:`QosProfile` or an iterable of them.

    Returns:
        The YAML text.
    """
    if isinstance(profiles, QosProfile):
        profiles = [profiles]
    profiles = list(profiles)
    if not profiles:
        return '[]'
    return '\n'.join(qos_profiles_yaml_lines(profiles))


def parse_offered_qos_profiles(text):
    """Parse an ``offered_qos_profiles`` string (channel metadata or version <= 8 metadata).

    Args:
        text: YAML text; empty means no profiles.

    Returns:
        List of :class:`QosProfile`.
    """
    if not text or not text.strip():
        return []
    data = yaml.safe_load(text)
    if data is None:
        return []
    if not isinstance(data, list):
        raise ConfigError('offered_qos_profiles', text, 'expected a YAML sequence')
    return [QosProfile.from_dict(item) for item in data]


def as_qos_profiles(qos):
    """Normalise a QoS argument to a tuple of :class:`QosProfile`.

    Args:
        qos: None (the default profile), a :class:`QosProfile`, a dict as in
            :meth:`QosProfile.from_dict`, an rclpy ``QoSProfile`` or a list of those.

    Returns:
        Tuple of profiles.
    """
    if qos is None:
        return (QosProfile(),)
    if isinstance(qos, (list, tuple)):
        return tuple(p for item in qos for p in as_qos_profiles(item))
    if isinstance(qos, QosProfile):
        return (qos,)
    if isinstance(qos, dict):
        return (QosProfile.from_dict(qos),)
    if hasattr(qos, 'reliability') and hasattr(qos, 'durability'):
        return (QosProfile.from_rclpy(qos),)
    raise ConfigTypeError('qos', qos, 'QosProfile, dict, rclpy QoSProfile or list of them')
