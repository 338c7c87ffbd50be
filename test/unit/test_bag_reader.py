"""The bag reader on bags written here with rosbags: older layouts, foreign messages.

The messages are built by the rosbags typestore from literal labels, not by our serializer.
"""

import numpy as np
from rosbags.rosbag2 import StoragePlugin, Writer
from rosbags.typesys import Stores, get_typestore

from pam_joint_control.analysis.bag_reader import read_bag

# plant/status as the simulator published it before oldest_duty_age_s was appended
OLDER_STATUS_LABEL = (
    "stamp_sec,stamp_nanosec,steps,lockstep_timeouts,rejected_duty_commands,both_open_commands,"
    "both_open_physical_steps,max_pressure_pa,finished,muscle_1_safe,muscle_2_safe,"
    "command_watchdog_trips,late_periods"
)
CURRENT_STATUS_LABEL = OLDER_STATUS_LABEL + ",oldest_duty_age_s"


def _status(typestore, label: str, data: list) -> bytes:
    types = typestore.types
    dimension = types["std_msgs/msg/MultiArrayDimension"](
        label=label, size=len(data), stride=len(data)
    )
    message = types["std_msgs/msg/Float64MultiArray"](
        layout=types["std_msgs/msg/MultiArrayLayout"](dim=[dimension], data_offset=0),
        data=np.asarray(data, dtype=np.float64),
    )
    return typestore.serialize_cdr(message, "std_msgs/msg/Float64MultiArray")


def test_a_status_of_an_earlier_layout_reads_with_nan_for_the_fields_it_lacks(tmp_path):
    typestore = get_typestore(Stores.ROS2_JAZZY)
    older = [1.0, 5e8, 1500.0, 0, 0, 0, 0, 250e3, 0, 0, 0, 2.0, 7.0]
    current = [1.0, 6e8, 1600.0, 0, 0, 0, 0, 251e3, 0, 0, 0, 2.0, 9.0, 0.004]
    foreign = [1.0, 7e8, 1.0, 2.0]
    with Writer(tmp_path / "bag", version=9, storage_plugin=StoragePlugin.MCAP) as writer:
        connection = writer.add_connection(
            "/plant/status", "std_msgs/msg/Float64MultiArray", typestore=typestore
        )
        writer.write(connection, 1, _status(typestore, OLDER_STATUS_LABEL, older))
        writer.write(connection, 2, _status(typestore, CURRENT_STATUS_LABEL, current))
        writer.write(connection, 3, _status(typestore, "stamp_sec,stamp_nanosec,a,b", foreign))
        # the older label with the current length: neither layout, so not ours
        writer.write(connection, 4, _status(typestore, OLDER_STATUS_LABEL, current))
    bag = read_bag(tmp_path / "bag")
    status = bag.series("plant/status")
    assert status.stamp_ns.tolist() == [1_500_000_000, 1_600_000_000]
    assert status.column("late_periods").tolist() == [7.0, 9.0]
    age = status.column("oldest_duty_age_s")
    assert np.isnan(age[0]) and age[1] == 0.004
    assert bag.malformed == {"/plant/status": 2}
