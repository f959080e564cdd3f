from setuptools import find_packages, setup

PACKAGE = "hand_controller"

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
        "Robot drivers behind the FollowJointTrajectory interface (LEAP Hand over Dynamixel, Flexiv RDK, "
        "the MOVO bridge, a mock) and the trajectory handling they share: validation against URDF "
        "limits, sampling, tolerances, watchdog and e-stop."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "driver_node = hand_controller.nodes.driver:main",
            "grasp_executor_node = hand_controller.nodes.grasp_executor:main",
            "wbr_node = hand_controller.nodes.wbr:main",
        ],
    },
)
