"""Quality of service of the graph's topics (part of the contract: what our writers offer and our readers ask)."""
from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy

# Control and sensor topics, as written: reliable, so a reliable reader (the recorder, ros2 bag) gets every
# message. The depth is the writer's history: a reliable KEEP_LAST writer drops a sample for a reader more
# than ``depth`` behind, so it covers a recorder lagging by up to a second at 1 kHz.
CONTROL = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.RELIABLE,
                     durability=DurabilityPolicy.VOLATILE)

# The same topics as the control loop reads them: best effort, which matches a reliable writer (ours) and a
# best-effort one (a hardware driver publishing with the sensor-data QoS) alike. Nothing is lost in lockstep,
# where one message per topic and step is in flight and a step whose duties do not come is re-sent; on the wall
# clock a retransmitted sample would come too late to use. The reader's protocol costs less: separate-process
# lockstep RTF 0.90-1.02 -> 0.93-1.18 against reliable readers (three alternated 5 s runs each).
CONTROL_READER = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=1000, reliability=ReliabilityPolicy.BEST_EFFORT,
                            durability=DurabilityPolicy.VOLATILE)

# The recorder keeps a deep queue so a burst never overwrites an unwritten message.
RECORDING = QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=5000, reliability=ReliabilityPolicy.RELIABLE,
                       durability=DurabilityPolicy.VOLATILE)
