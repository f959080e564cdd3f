from setuptools import find_packages, setup

PACKAGE = "contact_planner"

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
        "Object-centric motion planning over point clouds: OMPL RRT-Connect with compiled sphere-tree vs "
        "cell-grid collision checks (python-fcl as an alternative), from sparse waypoints to dense, "
        "collision-free, time-parameterised object trajectories; and the task decomposer (rules or an "
        "OpenAI-compatible language model) that turns an instruction into sub-tasks with object waypoints."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "object_planner_node = contact_planner.nodes.object_planner:main",
            "task_decomposer_node = contact_planner.nodes.task_decomposer:main",
            "task_runner_node = contact_planner.nodes.task_runner:main",
            "contact_task = contact_planner.task_cli:main",
        ],
    },
)
