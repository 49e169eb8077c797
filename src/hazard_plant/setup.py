from setuptools import find_packages, setup

package_name = "hazard_plant"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/hazard_plant"]),
        ("share/hazard_plant", ["package.xml"]),
        ("share/hazard_plant/config", ["config/paper.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hazard-guidance developers",
    maintainer_email="dev@hazard-guidance.invalid",
    description="The simulated true process, vehicles and sensors of hazard-guidance as a ROS 2 node",
    license="Apache-2.0",
    entry_points={"console_scripts": ["plant = hazard_plant.plant_node:main"]},
)
