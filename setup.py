"""ament_python package pam_joint; also installs with pip into a plain virtualenv."""
from glob import glob

from setuptools import setup

PACKAGE = "pam_joint"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=["pam_joint_control", "pam_joint_sim", "pam_joint_msgs_py"],
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=["setuptools", "numpy", "numba", "rosbags", "matplotlib", "tqdm"],
    extras_require={"test": ["pytest", "hypothesis", "mcap", "mcap-ros2-support"]},
    zip_safe=True,
    maintainer="pam_joint maintainers",
    maintainer_email="maintainers@pam-joint.dev",
    description="Torque and stiffness control of an antagonistic pneumatic-muscle joint (ROS 2 Jazzy)",
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "reference_generator = pam_joint_control.reference_generator_node:main",
            "allocator = pam_joint_control.allocator_node:main",
            "smc = pam_joint_control.smc_node:main",
            "plant_simulator = pam_joint_sim.plant_simulator_node:main",
            "recorder = pam_joint_control.recorder_node:main",
            "bringup = pam_joint_control.bringup:main",
            "demo = pam_joint_control.demo:main",
            "pam_joint_inspect = pam_joint_control.inspect_bag:main",
        ],
    },
)
