from setuptools import find_packages, setup

package_name = "hazard_observer"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/hazard_observer"]),
        ("share/hazard_observer", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hazard-guidance developers",
    maintainer_email="dev@hazard-guidance.invalid",
    description="The Galerkin Luenberger estimator of hazard-guidance as a ROS 2 node",
    license="Apache-2.0",
    entry_points={"console_scripts": [
        "observer = hazard_observer.observer_node:main",
        "reading_adapter = hazard_observer.reading_adapter:main",
    ]},
)
