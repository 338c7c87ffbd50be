"""Quality of service of the graph's topics, per role (part of the contract).

Reliability and durability must be compatible between the two ends; the history depth is not part
of QoS compatibility, so each end chooses its own:

- every publisher keeps a deep history (``CONTROL``): a reliable KEEP_LAST writer drops a sample
  for a reader more than ``depth`` behind, so the writer's depth bounds how far a deep reader (a
  recorder, a lockstep node catching up after a stall) may trail without losing one;
- a lockstep node's subscriptions (``input_sync: exact``, the simulator's ``clock_mode:
  lockstep``) are as deep (``LOCKSTEP_READER``): a node that stalled catches up on every step it
  missed, in order (docs/decisions/0019);
- a real-time node's subscriptions (``input_sync: latest``, ``clock_mode: realtime``) keep only
  the newest sample (``REALTIME_READER``): a node that fell behind acts on the newest data
  instead of working through stale ones in order, one control step each. They are best effort:
  a sample lost on the wire is stale by the time a resend would come, and a reliable reader's
  acknowledgements cost both processes of the deployment layout about half their late periods
  (docs/decisions/0022); a lockstep reader stays reliable, as its catch-up needs
  (docs/decisions/0001). A best-effort reader also takes a hardware driver's sensor-data QoS;
- the recorder's subscriptions keep the deepest queue (``RECORDING``).

Every endpoint's history, depth and reliability can be overridden at start-up through rclpy's
``qos_overrides.<resolved topic>.<publisher|subscription>.<history|depth|reliability>`` parameters
(``OVERRIDABLE``), e.g. ``-p qos_overrides./joint_states.subscription.depth:=50``.
"""

from __future__ import annotations

import copy

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy
from rclpy.qos_overriding_options import QoSOverridingOptions

# Every publisher of the graph, and a lockstep node's subscriptions: reliable, so lockstep never
# loses a step. The depth covers a reader lagging by up to a second at 1 kHz.
CONTROL = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# A lockstep node's subscriptions: as deep as the writers, so a stalled node misses no step.
LOCKSTEP_READER = CONTROL

# A real-time node's subscriptions: the newest sample only, best effort. A node woken late takes
# one message per topic and steps once on it; every older one is stale by then (the simulator
# steps on a fixed 1 ms grid with whatever duties it holds), and so would be a resent one.
REALTIME_READER = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1,
    reliability=ReliabilityPolicy.BEST_EFFORT,
    durability=DurabilityPolicy.VOLATILE,
)

# The recorder keeps a deep queue so a burst never overwrites an unwritten message.
RECORDING = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# A node's mode, as its parameters say it (input_sync for the controllers, clock_mode for the
# simulator), -> the profile of its subscriptions.
READER_OF_MODE = {
    "exact": LOCKSTEP_READER,
    "lockstep": LOCKSTEP_READER,
    "latest": REALTIME_READER,
    "realtime": REALTIME_READER,
}
# The parameters that say a node's mode, in the order they are asked.
MODE_PARAMETERS = ("input_sync", "clock_mode")


def subscription_profile(mode: str | None) -> QoSProfile:
    """Return the profile of a node's subscriptions in ``mode`` (a READER_OF_MODE key).

    A node that declares no mode (None: a bench, a tool) gets the deep ``CONTROL`` profile, which
    loses nothing. An unknown mode raises ValueError naming the known ones.
    """
    if mode is None:
        return CONTROL
    try:
        return READER_OF_MODE[mode]
    except KeyError:
        raise ValueError(f"no QoS for mode {mode!r}; known: {sorted(READER_OF_MODE)}") from None


def own_copy(profile: QoSProfile) -> QoSProfile:
    """Return a copy of ``profile`` for one endpoint.

    rclpy applies qos_overrides parameters to the profile object it is given, in place: one
    endpoint's override must not change the contract's constant, nor every other endpoint made
    from it afterwards.
    """
    return copy.copy(profile)


def overriding_options() -> QoSOverridingOptions:
    """Return the options that declare an endpoint's qos_overrides parameters.

    History, depth and reliability, read-only: they apply when the endpoint is created.
    """
    return QoSOverridingOptions.with_default_policies()


# The policies OVERRIDABLE through qos_overrides parameters (what with_default_policies declares).
OVERRIDABLE = tuple(kind.name.lower() for kind in overriding_options().policy_kinds)


def describe(profile: QoSProfile) -> str:
    """Return ``profile`` in a few words, for the topic table: reliable, keep-last 1000."""
    reliability = profile.reliability.name.lower().replace("_", "-")
    if profile.history == HistoryPolicy.KEEP_ALL:
        return f"{reliability}, keep-all"
    return f"{reliability}, keep-last {profile.depth}"
