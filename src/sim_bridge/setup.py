from setuptools import find_packages, setup

PACKAGE = "sim_bridge"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Contact manipulation maintainers",
    maintainer_email="maintainers@contact-manipulation.dev",
    description=(
        "pybullet stand-ins of the robot cell: robots with the ROS interface of their real drivers, an "
        "RGB-D camera in the RealSense layout, seeded scenes (rigid, articulated, cloth, rope, "
        "plasticine) and ground-truth services."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "sim_node = sim_bridge.nodes.sim:main",
        ],
    },
)
