from glob import glob

from setuptools import find_packages, setup

package_name = "irb1200_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        # ros2 launch irb1200_bringup cell.launch.yaml | mission.launch.py; the nodes' parameter files
        ("share/" + package_name + "/launch", sorted(glob("launch/*.launch.*"))),
        ("share/" + package_name + "/config", sorted(glob("config/*.yaml"))),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IRB 1200 cell maintainers",
    maintainer_email="maintainers@irb1200-cell.org",
    description="Starts the IRB 1200 work cell: node registry, mission, goals (the irb1200 CLI).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "irb1200 = irb1200_bringup.cli:main",
        ],
    },
)
