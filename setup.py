"""ament_python package: ``colcon build`` on a Jazzy install, or ``pip install -e .`` in the
venv."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "conn_maint"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, PACKAGE + ".*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + PACKAGE]),
        ("share/" + PACKAGE, ["package.xml"]),
        ("share/" + PACKAGE + "/config", glob("config/*.yaml")),
        ("share/" + PACKAGE + "/launch", glob("launch_scripts/*.launch.py")),
        ("share/" + PACKAGE + "/foxglove", glob("foxglove/*.json")),
    ],
    package_data={PACKAGE: ["py.typed"]},
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="conn_maint developers",
    maintainer_email="conn-maint@example.org",
    description="Distributed connectivity maintenance under communication failure and noise",
    license="Apache-2.0",
    tests_require=["pytest"],
    entry_points={
        "console_scripts": [
            "conn-maint = conn_maint.cli.main:main",
            "core_node = conn_maint.ros.core_node:main",
            "world_node = conn_maint.ros.world_node:main",
            "relay_node = conn_maint.ros.relay_node:main",
            "robot_node = conn_maint.ros.robot_node:main",
            "monitor_node = conn_maint.ros.monitor_node:main",
            "supervisor = conn_maint.cli.run:standalone_main",
            "mission_start = conn_maint.ros.mission_start:main",
        ],
    },
)
