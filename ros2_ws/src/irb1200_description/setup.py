from glob import glob

from setuptools import find_packages, setup

package_name = "irb1200_description"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml") + glob("config/*.xml")),
        ("share/" + package_name + "/urdf", glob("urdf/*.urdf")),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IRB 1200 cell maintainers",
    maintainer_email="maintainers@irb1200-cell.org",
    description="ABB IRB 1200 and work-cell model: parameters, URDF, kinematics, dynamics.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "irb1200_urdf = irb1200_description.urdf:main",
        ],
    },
)
