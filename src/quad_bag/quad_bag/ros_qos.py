"""Convert between rclpy QoS profiles and rosbag2's QoS dictionaries."""
from __future__ import annotations

from typing import Any

from rclpy.duration import Duration
from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    LivelinessPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

from quad_bag.metadata import qos_profile_dict

_NS_PER_S = 1_000_000_000


def _duration_dict(duration: Duration) -> dict[str, int]:
    ns = duration.nanoseconds
    return {'sec': ns // _NS_PER_S, 'nsec': ns % _NS_PER_S}


def qos_to_dict(qos: QoSProfile) -> dict[str, Any]:
    """rosbag2's v9 dictionary of an rclpy profile (as offered by a publisher)."""
    return qos_profile_dict(
        history=HistoryPolicy(qos.history).name.lower(), depth=qos.depth,
        reliability=ReliabilityPolicy(qos.reliability).name.lower(),
        durability=DurabilityPolicy(qos.durability).name.lower(),
        liveliness=LivelinessPolicy(qos.liveliness).name.lower(),
        deadline=_duration_dict(qos.deadline), lifespan=_duration_dict(qos.lifespan),
        liveliness_lease_duration=_duration_dict(qos.liveliness_lease_duration),
        avoid_ros_namespace_conventions=qos.avoid_ros_namespace_conventions)


def _policy(enum: Any, value: Any, default: Any) -> Any:
    if isinstance(value, int):
        return enum(value)
    try:
        return enum[str(value).upper()]
    except KeyError:
        return default


def adapted_qos(offered: list[dict[str, Any]], depth: int) -> QoSProfile:
    """A subscription profile compatible with every offered profile, as rosbag2 adapts it.

    Reliable only if every publisher is reliable, transient-local only if every publisher is,
    keep-last with ``depth``.
    """
    reliable = bool(offered) and all(
        _policy(ReliabilityPolicy, p.get('reliability'), ReliabilityPolicy.RELIABLE)
        == ReliabilityPolicy.RELIABLE for p in offered)
    latched = bool(offered) and all(
        _policy(DurabilityPolicy, p.get('durability'), DurabilityPolicy.VOLATILE)
        == DurabilityPolicy.TRANSIENT_LOCAL for p in offered)
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if latched
                    else DurabilityPolicy.VOLATILE))


def playback_qos(offered: list[dict[str, Any]], depth: int) -> QoSProfile:
    """The profile a player offers for a recorded topic: the recorded reliability and
    durability (of the first recorded publisher), keep-last with ``depth``."""
    first = offered[0] if offered else {}
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=_policy(ReliabilityPolicy, first.get('reliability', 'reliable'),
                            ReliabilityPolicy.RELIABLE),
        durability=_policy(DurabilityPolicy, first.get('durability', 'volatile'),
                           DurabilityPolicy.VOLATILE))
