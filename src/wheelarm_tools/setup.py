from setuptools import find_packages, setup

package_name = "wheelarm_tools"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{package_name}"]),
        (f"share/{package_name}", ["package.xml"]),
    ],
    install_requires=["setuptools"],
    zip_safe=True,
    maintainer="wheelarm developers",
    maintainer_email="dev@example.com",
    description="The wheelarm command, studies, figures, bag reports and the main job (demo).",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "wheelarm = wheelarm_tools.cli:main",
            "report = wheelarm_tools.report_cli:main",
            "demo = wheelarm_tools.demo:main",
        ],
    },
)
