from setuptools import find_packages, setup

package_name = "irb1200_foxglove"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/layouts", ["layouts/irb1200_cell.json"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IRB 1200 cell maintainers",
    maintainer_email="maintainers@irb1200-cell.org",
    description="The graph live in Foxglove: a Foxglove WebSocket server node (foxglove-sdk).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "foxglove_server = irb1200_foxglove.nodes.foxglove_server:main",
        ],
    },
)
