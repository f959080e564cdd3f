from setuptools import find_packages, setup

PACKAGE = "contact_net"

setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    # The shipped network checkpoint and its model card (contact_net.core.network.predictor.shipped_checkpoint).
    package_data={PACKAGE: ["checkpoints/*.safetensors", "checkpoints/*.md"]},
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="Contact manipulation maintainers",
    maintainer_email="maintainers@contact-manipulation.dev",
    description=(
        "The contact-point and contact-force heatmap network (PointNet++ + CVAE): data synthesis, "
        "training and inference."
    ),
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "contact_net = contact_net.cli:main",
            "heatmap_node = contact_net.nodes.heatmap:main",
        ],
    },
)
