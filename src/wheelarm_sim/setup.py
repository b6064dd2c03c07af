from setuptools import find_packages, setup

package_name = "wheelarm_sim"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (f"share/{package_name}/config", ["config/simulator.yaml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wheelarm developers",
    maintainer_email="dev@example.com",
    description="Simulator of the wheel-arm robot for the wheelarm stack.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "simulator = wheelarm_sim.node:main",
        ],
    },
)
