"""Robot models and robot assemblies: URDFs + meshes of the LEAP Hand, Allegro, Flexiv Rizon 4s and the Kinova
MOVO arm (package data, with their provenance and licences in ``robots/SOURCES.md``), and arm + hand robots
composed from them as described by ``config/robots/<name>.yaml``.

ROS-free (numpy + PyYAML): ``urdf_path("leap_hand_right")`` gives a part's URDF, ``load_robot("flexiv_leap")``
the assembled robot with its controller groups, limits and tip frames (:class:`RobotDescription`).
"""

from contact_description.description import (
    JointLimit,
    MirroredGroup,
    Mount,
    RobotDescription,
    cache_dir,
    joint_limits,
    limit_array,
    load_robot,
    write_urdf,
)
from contact_description.paths import (
    available_parts,
    available_robots,
    config_dirs,
    config_path,
    models_dir,
    package_dir,
    robots_dir,
    urdf_path,
)

__all__ = [
    "JointLimit",
    "MirroredGroup",
    "Mount",
    "RobotDescription",
    "available_parts",
    "available_robots",
    "cache_dir",
    "config_dirs",
    "config_path",
    "joint_limits",
    "limit_array",
    "load_robot",
    "models_dir",
    "package_dir",
    "robots_dir",
    "urdf_path",
    "write_urdf",
]
