"""QoS of the recorder's subscriptions and of the player's publishers, matched to a topic's.

:func:`subscription_qos` gives the ``recorder`` a profile that matches every publisher the
graph shows, :func:`offered_qos` converts those publishers' profiles into what the bag
records, and :func:`publisher_qos` turns the choice of
:func:`~h4_control.analysis.playback.playback_qos` into the ``player``'s profile for a topic.
The rules: ``doc/recording.md`` (The recorder node, The player node).
"""

from __future__ import annotations

from typing import TYPE_CHECKING, Any

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import (
    Qos,
    QosDurability,
    QosHistory,
    QosLiveliness,
    QosReliability,
    QosTime,
)

from h4_control.recording.session import QOS_DEPTH

if TYPE_CHECKING:
    from collections.abc import Sequence

    from rclpy.topic_endpoint_info import TopicEndpointInfo

    from h4_control.analysis.playback import PublisherQos

__all__ = ['offered_qos', 'publisher_qos', 'subscription_qos']


def _qos_time(duration: Any) -> QosTime:
    ns = int(duration.nanoseconds)
    return QosTime(ns // 1_000_000_000, ns % 1_000_000_000)


def offered_qos(info: TopicEndpointInfo) -> Qos:
    """Convert a publisher's QoS profile (as the graph reports it) to rosbags' record."""
    p = info.qos_profile
    return Qos(
        history=QosHistory(int(p.history)),
        depth=int(p.depth),
        reliability=QosReliability(int(p.reliability)),
        durability=QosDurability(int(p.durability)),
        deadline=_qos_time(p.deadline),
        lifespan=_qos_time(p.lifespan),
        liveliness=QosLiveliness(int(p.liveliness)),
        liveliness_lease_duration=_qos_time(p.liveliness_lease_duration),
        avoid_ros_namespace_conventions=bool(p.avoid_ros_namespace_conventions),
    )


def subscription_qos(publishers: Sequence[TopicEndpointInfo]) -> QoSProfile:
    """The QoS that matches every publisher: reliable unless one is best effort.

    Transient-local when every publisher is; keep-last ``QOS_DEPTH`` (messages).
    """
    best_effort = any(
        p.qos_profile.reliability == ReliabilityPolicy.BEST_EFFORT for p in publishers
    )
    latched = bool(publishers) and all(
        p.qos_profile.durability == DurabilityPolicy.TRANSIENT_LOCAL for p in publishers
    )
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=QOS_DEPTH,
        reliability=ReliabilityPolicy.BEST_EFFORT if best_effort else ReliabilityPolicy.RELIABLE,
        durability=DurabilityPolicy.TRANSIENT_LOCAL if latched else DurabilityPolicy.VOLATILE,
    )


def publisher_qos(q: PublisherQos) -> QoSProfile:
    """The player's profile for a topic: ``q``'s reliability, durability and keep-last depth."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST,
        depth=q.depth,
        reliability=ReliabilityPolicy.RELIABLE if q.reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(
            DurabilityPolicy.TRANSIENT_LOCAL if q.transient_local else DurabilityPolicy.VOLATILE
        ),
    )
