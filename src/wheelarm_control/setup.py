from setuptools import find_packages, setup

package_name = "wheelarm_control"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
        (
            f"share/{package_name}/config",
            ["config/robot.yaml", "config/controller.yaml", "config/ros2_control_controllers.yaml"],
        ),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wheelarm developers",
    maintainer_email="dev@example.com",
    description="Sliding-mode transformation controller with LQR switch for a wheel-arm robot.",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "controller = wheelarm_control.node:main",
            "effort_watchdog = wheelarm_control.effort_watchdog:main",
        ],
    },
)
