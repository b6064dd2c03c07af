from setuptools import find_packages, setup

package_name = "wheelarm_bag"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", ["config/foxglove_layout.json"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wheelarm developers",
    maintainer_email="dev@example.com",
    description="Record, replay, re-run and recover wheelarm runs (rosbag2 via rosbags).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "recorder = wheelarm_bag.recorder:main",
            "player = wheelarm_bag.player:main",
            "recover = wheelarm_bag.recover:main",
            "rerun = wheelarm_bag.rerun:main",
        ],
    },
)
