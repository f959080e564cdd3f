from pathlib import Path

from setuptools import find_namespace_packages, setup

PACKAGE = "contact_description"
HERE = Path(__file__).resolve().parent
# The models are package data (found with importlib.resources in an editable pip install and in a
# colcon install alike) and are also installed under share/<pkg>/ for ROS users who look there.
DATA_DIRS = ("robots", "models")


def package_data_files() -> list[str]:
    root = HERE / PACKAGE
    return sorted(str(p.relative_to(root)) for d in DATA_DIRS for p in (root / d).rglob("*") if p.is_file())


def share_data_files() -> list[tuple[str, list[str]]]:
    by_dir: dict[str, list[str]] = {}
    for rel in package_data_files():
        by_dir.setdefault(f"share/{PACKAGE}/{Path(rel).parent.as_posix()}", []).append(f"{PACKAGE}/{rel}")
    return sorted(by_dir.items())


setup(
    name=PACKAGE,
    version="0.1.0",
    # The data folders are listed as (namespace) packages too: setuptools only installs package data of
    # listed packages.
    packages=find_namespace_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    package_data={PACKAGE: package_data_files()},
    include_package_data=True,
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        *share_data_files(),
    ],
    install_requires=["setuptools"],
    zip_safe=False,  # pybullet and pinocchio open the URDFs and meshes as files
    maintainer="Contact manipulation maintainers",
    maintainer_email="maintainers@contact-manipulation.dev",
    description=(
        "Robot models (URDF + meshes of the LEAP Hand, Allegro, a parallel gripper, Flexiv Rizon 4s and "
        "Kinova MOVO arm) and the ROS-free assembly of arm + hand robots from them, with controller "
        "groups, limits and tip frames."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
        ],
    },
)
