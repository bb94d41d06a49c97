from setuptools import find_packages, setup

package_name = "irb1200_plumbing"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["fastdds.xml", "fastdds_localhost.xml"]},  # the profiles use_discovery_profile sets
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # the profiles are read beside the module
    maintainer="IRB 1200 cell maintainers",
    maintainer_email="maintainers@irb1200-cell.org",
    description="The IRB 1200 cell's ROS plumbing: topics, QoS, node runner, CDR streams, intra-process bus.",
    license="Apache-2.0",
)
