from setuptools import find_packages, setup

package_name = "irb1200_tasks"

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
    description="IRB 1200 task sequencer, goals and task planning.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "task_sequencer = irb1200_tasks.nodes.task_sequencer:main",
        ],
    },
)
