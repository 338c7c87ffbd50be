"""Launch one pam_joint graph with a full ROS 2 install.

Usage: `ros2 launch pam_joint pam_joint.launch.py`.

Arguments: namespace (one joint per namespace), clock_mode (lockstep | realtime),
duration_s (0: run until stopped), duty_map (averaging | paper), control_law (sliding_mode | pid),
params_file. The identification run (open loop, no allocator) is
`python -m pam_joint_control.graph.bringup --scenario fig5_identification`.
Without ROS's launch (as on the project's own machines) use
`python -m pam_joint_control.graph.bringup`, which starts the same processes.
"""

import os

from ament_index_python.packages import get_package_share_directory
from launch.actions import DeclareLaunchArgument
from launch.conditions import IfCondition
from launch.substitutions import LaunchConfiguration, PythonExpression
from launch_ros.actions import Node

from launch import LaunchDescription


def generate_launch_description():
    default_params = os.path.join(
        get_package_share_directory("pam_joint"), "config", "pam_joint.yaml"
    )
    namespace = LaunchConfiguration("namespace")
    params_file = LaunchConfiguration("params_file")
    clock_mode = LaunchConfiguration("clock_mode")
    use_sim_time = PythonExpression(["'", clock_mode, "' == 'lockstep'"])
    duty_map = LaunchConfiguration("duty_map")
    control_law = LaunchConfiguration("control_law")
    record = LaunchConfiguration("record")

    def controller(executable, name, extra=None):
        parameters = [params_file, {"use_sim_time": use_sim_time}]
        if extra:
            parameters.append(extra)
        return Node(
            package="pam_joint",
            executable=executable,
            name=name,
            namespace=namespace,
            parameters=parameters,
            output="screen",
        )

    return LaunchDescription(
        [
            DeclareLaunchArgument("namespace", default_value=""),
            DeclareLaunchArgument("params_file", default_value=default_params),
            DeclareLaunchArgument("clock_mode", default_value="lockstep"),
            DeclareLaunchArgument("duration_s", default_value="0.0"),
            DeclareLaunchArgument("duty_map", default_value="averaging"),
            DeclareLaunchArgument(
                "control_law", default_value="sliding_mode", choices=["sliding_mode", "pid"]
            ),
            DeclareLaunchArgument(
                "record", default_value="", description="bag folder; empty: no recording"
            ),
            controller("reference_generator", "reference_generator"),
            controller("allocator", "allocator"),
            controller(
                "smc",
                "smc_1",
                {"muscle_index": 1, "duty_map": duty_map, "control_law": control_law},
            ),
            controller(
                "smc",
                "smc_2",
                {"muscle_index": 2, "duty_map": duty_map, "control_law": control_law},
            ),
            Node(
                package="pam_joint",
                executable="recorder",
                name="recorder",
                namespace=namespace,
                parameters=[params_file, {"bag_path": record}],
                output="screen",
                condition=IfCondition(PythonExpression(["'", record, "' != ''"])),
            ),
            Node(
                package="pam_joint",
                executable="plant_simulator",
                name="plant_simulator",
                namespace=namespace,
                parameters=[
                    params_file,
                    {"clock_mode": clock_mode, "duration_s": LaunchConfiguration("duration_s")},
                ],
                output="screen",
            ),
        ]
    )
