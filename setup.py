"""ament_python package pam_joint; also installs with pip into a plain virtualenv."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "pam_joint"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=["pam_joint_control*", "pam_joint_sim*", "pam_joint_msgs_py*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config", glob("config/*.yaml")),
        (f"share/{PACKAGE}/launch", glob("launch/*.launch.py")),
    ],
    install_requires=[
        "setuptools", "numpy", "numba", "rosbags", "matplotlib", "tqdm", "joblib"
    ],
    extras_require={"test": ["pytest", "hypothesis", "mcap", "mcap-ros2-support"]},
    zip_safe=True,
    maintainer="pam_joint maintainers",
    maintainer_email="maintainers@pam-joint.dev",
    description=(
        "Torque and stiffness control of an antagonistic pneumatic-muscle joint (ROS 2 Jazzy)"
    ),
    license="Apache-2.0",
    python_requires=">=3.11",
    entry_points={
        "console_scripts": [
            "reference_generator = pam_joint_control.nodes.reference_generator:main",
            "allocator = pam_joint_control.nodes.allocator:main",
            "smc = pam_joint_control.nodes.muscle_force_controller:main",
            "plant_simulator = pam_joint_control.nodes.plant_simulator:main",
            "recorder = pam_joint_control.nodes.recorder:main",
            "bringup = pam_joint_control.graph.bringup:main",
            "composed = pam_joint_control.graph.composed:main",
            "demo = pam_joint_control.graph.demo:main",
            "pam_joint_inspect = pam_joint_control.analysis.inspector:main",
        ],
    },
)
