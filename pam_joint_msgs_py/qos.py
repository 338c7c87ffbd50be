"""Quality of service of the graph's topics (part of the contract: both ends must agree)."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Control and sensor topics: reliable so lockstep never loses a step; a short
# queue because only the newest message matters to a controller.
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=10, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

# The recorder keeps a deep queue so a burst never overwrites an unwritten message.
RECORDING = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
