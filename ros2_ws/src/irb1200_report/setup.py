from setuptools import find_packages, setup

package_name = "irb1200_report"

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
    description="IRB 1200 mission report from a bag: metrics, plots, pages.",
    license="Apache-2.0",
)
