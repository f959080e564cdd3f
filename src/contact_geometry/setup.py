from setuptools import find_packages, setup

PACKAGE = "contact_geometry"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Contact manipulation maintainers",
    maintainer_email="maintainers@contact-manipulation.dev",
    description=(
        "The ROS-free math layer every package uses: rotations and transforms, farthest-point sampling, mass "
        "properties, cache files, strict configuration parsing, contact wrenches and the contact-force program."
    ),
    license="Apache-2.0",
    entry_points={"console_scripts": []},
)
