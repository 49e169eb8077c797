from setuptools import find_packages, setup

package_name = "hazard_guidance"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/hazard_guidance"]),
        ("share/hazard_guidance", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hazard-guidance developers",
    maintainer_email="dev@hazard-guidance.invalid",
    description="Accumulated mass, mixed guidance and sensor health of hazard-guidance as a ROS 2 node",
    license="Apache-2.0",
    entry_points={"console_scripts": ["guidance = hazard_guidance.guidance_node:main"]},
)
