from setuptools import find_packages, setup

package_name = "hazard_bag"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hazard-guidance developers",
    maintainer_email="dev@hazard-guidance.invalid",
    description="MCAP bags of the hazard graph: recorder and player nodes, info, export, report",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "recorder = hazard_bag.recorder_node:main",
        "player = hazard_bag.player_node:main",
    ]},
)
