from setuptools import find_packages, setup

package_name = "irb1200_control"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="IRB 1200 cell maintainers",
    maintainer_email="maintainers@irb1200-cell.org",
    description="IRB 1200 plant simulator, encoder quantizer, joint controllers and payload estimator.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "plant_simulator = irb1200_control.nodes.plant_simulator:main",
            "encoder_quantizer = irb1200_control.nodes.encoder_quantizer:main",
            "joint_controller = irb1200_control.nodes.joint_controller:main",
            "payload_estimator = irb1200_control.nodes.payload_estimator:main",
            "state_publisher = irb1200_control.nodes.state_publisher:main",
            "cell_markers = irb1200_control.nodes.cell_markers:main",
        ],
    },
)
