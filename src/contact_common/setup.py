from setuptools import find_packages, setup

PACKAGE = "contact_common"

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
        "Shared plumbing of the contact-synthesis stack: msg/numpy conversions, the node runner, the error "
        "convention, graph bring-up, rosbag2 record/play and the test harness."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "contact_bag = contact_common.bag_cli:main",
            "contact_launch = contact_common.bringup:main",
        ],
    },
)
