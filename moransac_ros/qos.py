"""QoS profiles of the nodes' topics, by name of the ``reliability`` parameter."""

from __future__ import annotations

from rclpy.qos import (
    DurabilityPolicy,
    HistoryPolicy,
    QoSProfile,
    ReliabilityPolicy,
)

__all__ = [
    'RELIABILITY',
    'input_qos',
    'latched_qos',
    'output_qos',
    'replay_qos',
]

RELIABILITY = {'reliable': ReliabilityPolicy.RELIABLE,
               'best_effort': ReliabilityPolicy.BEST_EFFORT}
"""Values of the ``reliability`` parameter."""


def input_qos(reliability: str) -> QoSProfile:
    """Camera inputs: keep the last message only, ``reliability`` as named."""
    if reliability not in RELIABILITY:
        raise ValueError(f'reliability must be one of {", ".join(RELIABILITY)}, got '
                         f'{reliability!r}')
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1,
                      reliability=RELIABILITY[reliability])


def output_qos(depth: int = 2) -> QoSProfile:
    """Results: reliable, keep-last ``depth``, volatile."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE)


def latched_qos(depth: int = 10) -> QoSProfile:
    """
    Return the QoS of a state: reliable, keep-last ``depth``, transient local.

    A state: reliable, keep-last ``depth``, transient local, so that a subscriber that
    joins late (``ros2 topic echo`` after a pick) still gets the latest.
    """
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth,
                      reliability=ReliabilityPolicy.RELIABLE,
                      durability=DurabilityPolicy.TRANSIENT_LOCAL)


def replay_qos(reliable: bool, transient_local: bool, depth: int = 10) -> QoSProfile:
    """Return the QoS of a replayed topic, as its recorded publisher offered it."""
    return QoSProfile(
        history=HistoryPolicy.KEEP_LAST, depth=depth,
        reliability=ReliabilityPolicy.RELIABLE if reliable else ReliabilityPolicy.BEST_EFFORT,
        durability=(DurabilityPolicy.TRANSIENT_LOCAL if transient_local
                    else DurabilityPolicy.VOLATILE))
