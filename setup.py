"""ament_python package setup for maglev_guideway.

Installs with ``pip install -e .`` (a venv; the ROS 2 Jazzy PyPI wheels come from the ``ros``
extra) or with ``colcon build`` in a ROS 2 workspace (where the system rclpy is used and the
extra must not be installed).
"""
from glob import glob

from setuptools import Extension, find_packages, setup

package_name = "maglev_guideway"

setup(
    name=package_name,
    version="0.1.0",
    packages=find_packages(exclude=["test", "test.*", "bench"]),
    data_files=[
        ("share/ament_index/resource_index/packages", ["resource/" + package_name]),
        ("share/" + package_name, ["package.xml"]),
        ("share/" + package_name + "/config", glob("config/*.yaml")),
        ("share/" + package_name + "/msg_schemas", glob("msg_schemas/*")),
        ("share/" + package_name + "/launch", glob("launch/*.launch.py") + glob("launch/*.launch.xml")),
    ],
    package_data={package_name: ["bag/definitions/*.msg", "bag/definitions/*.json"]},
    include_package_data=True,
    python_requires=">=3.10",
    # requirements.txt repeats this list for a colcon workspace (test_packaging checks they agree).
    install_requires=[
        "numpy>=1.24",
        "scipy>=1.10",
        "PyYAML>=6",
        "matplotlib>=3.6",
        "mcap>=1.1",
        "mcap-ros2-support>=0.5",
        "threadpoolctl>=3.1",
    ],
    extras_require={
        # ROS 2 Jazzy from PyPI wheels, for machines without a system ROS. Never install this
        # extra on a machine with ROS from apt: its rclpy must be used instead.
        "ros": ["ros-jazzy-rclpy[fastrtps]", "ros-jazzy-common-interfaces"],
        "test": ["pytest>=7", "rosbags>=0.9", "colcon-core", "colcon-ros", "dask[distributed]>=2023.1",
                 "ruff>=0.17,<0.18"],
        "dask": ["dask[distributed]>=2023.1"],
    },
    # The model's inner loops in C (plain CPython buffers, no numpy headers). Optional: where it
    # cannot be built (no compiler), the numpy twins of maglev_guideway.model.kernels are used.
    # Likewise the EMS vehicle's RK4 integration (twin: the Python loops of vehicle/ems.py).
    ext_modules=[Extension("maglev_guideway.model._kernels", ["maglev_guideway/model/_kernels.c"],
                           extra_compile_args=["-O3", "-ffp-contract=off"], optional=True),
                 Extension("maglev_guideway.vehicle._ems_kernels", ["maglev_guideway/vehicle/_ems_kernels.c"],
                           extra_compile_args=["-O3", "-ffp-contract=off"], optional=True),
                 Extension("maglev_guideway.studies._coupled_kernels", ["maglev_guideway/studies/_coupled_kernels.c"],
                           depends=["maglev_guideway/model/_kernels.c", "maglev_guideway/vehicle/_ems_kernels.c"],
                           extra_compile_args=["-O3", "-ffp-contract=off"], optional=True)],
    zip_safe=False,
    maintainer="maglev_guideway maintainers",
    maintainer_email="maintainers@maglev-guideway.invalid",
    description="Maglev vehicle-guideway co-simulation (Wang et al. 2007 double-deck guideway) for ROS 2",
    license="Apache-2.0",
    entry_points={
        "console_scripts": [
            "maglev-guideway = maglev_guideway.cli.main:main",
            "guideway_node = maglev_guideway.nodes.guideway_node:main",
            "vehicle_node = maglev_guideway.nodes.vehicle_node:main",
        ],
    },
)
