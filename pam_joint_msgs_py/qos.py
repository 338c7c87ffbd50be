"""Quality of service of the graph's topics (part of the contract: both ends must agree)."""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Control and sensor topics: reliable so lockstep never loses a step. The
# depth is the writer's history: a reliable KEEP_LAST writer drops a sample
# for a reader more than ``depth`` behind, so it covers a recorder lagging
# by up to a second at 1 kHz; the controllers themselves never lag.
CONTROL = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=1000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)

# The recorder keeps a deep queue so a burst never overwrites an unwritten message.
RECORDING = QoSProfile(
    history=HistoryPolicy.KEEP_LAST,
    depth=5000,
    reliability=ReliabilityPolicy.RELIABLE,
    durability=DurabilityPolicy.VOLATILE,
)
