"""QoS of the recorder's subscriptions and the player's publishers, from the publishers' own."""

from __future__ import annotations

from types import SimpleNamespace

from rclpy.duration import Duration
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rosbags.interfaces import QosDurability, QosHistory, QosReliability, QosTime

from h4_control.analysis.playback import PublisherQos
from h4_control.recording.session import QOS_DEPTH
from h4_control.ros.qos_match import offered_qos, publisher_qos, subscription_qos

RELIABLE, BEST_EFFORT = ReliabilityPolicy.RELIABLE, ReliabilityPolicy.BEST_EFFORT
VOLATILE, LATCHED = DurabilityPolicy.VOLATILE, DurabilityPolicy.TRANSIENT_LOCAL


def publisher(reliability, durability, depth=10):
    """A publisher as ``get_publishers_info_by_topic`` reports it (its QoS profile)."""
    profile = QoSProfile(depth=depth, reliability=reliability, durability=durability)
    return SimpleNamespace(qos_profile=profile)


def test_the_subscription_matches_every_publisher():
    q = subscription_qos([publisher(RELIABLE, VOLATILE)])
    assert (q.reliability, q.durability) == (RELIABLE, VOLATILE)
    assert (q.history, q.depth) == (HistoryPolicy.KEEP_LAST, QOS_DEPTH)
    q = subscription_qos([publisher(RELIABLE, LATCHED), publisher(BEST_EFFORT, LATCHED)])
    assert (q.reliability, q.durability) == (BEST_EFFORT, LATCHED)
    q = subscription_qos([publisher(RELIABLE, LATCHED), publisher(RELIABLE, VOLATILE)])
    assert (q.reliability, q.durability) == (RELIABLE, VOLATILE)
    q = subscription_qos([])
    assert (q.reliability, q.durability) == (RELIABLE, VOLATILE)


def test_an_offered_profile_is_recorded_as_rosbags_qos():
    info = publisher(BEST_EFFORT, LATCHED, depth=7)
    info.qos_profile.deadline = Duration(seconds=1, nanoseconds=5)
    q = offered_qos(info)
    assert (q.history, q.depth) == (QosHistory.KEEP_LAST, 7)
    assert (q.reliability, q.durability) == (
        QosReliability.BEST_EFFORT,
        QosDurability.TRANSIENT_LOCAL,
    )
    assert q.deadline == QosTime(1, 5)
    assert q.avoid_ros_namespace_conventions is False


def test_the_player_publishes_with_the_chosen_profile():
    q = publisher_qos(PublisherQos(reliable=True, transient_local=False, depth=1000))
    assert (q.reliability, q.durability, q.depth) == (RELIABLE, VOLATILE, 1000)
    assert q.history == HistoryPolicy.KEEP_LAST
    q = publisher_qos(PublisherQos(reliable=False, transient_local=True, depth=5000))
    assert (q.reliability, q.durability, q.depth) == (BEST_EFFORT, LATCHED, 5000)
