from setuptools import find_packages, setup

package_name = "hazard_bringup"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    package_data={package_name: ["py.typed", "fastdds_discovery.xml"]},
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/hazard_bringup"]),
        ("share/hazard_bringup", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="hazard-guidance developers",
    maintainer_email="dev@hazard-guidance.invalid",
    description="hazard run: starts the plant, observer and guidance nodes as processes and reports the study",
    license="Apache-2.0",
    entry_points={"console_scripts": ["hazard = hazard_bringup.cli:main",
                                      "composed = hazard_bringup.composed:main"]},
)
