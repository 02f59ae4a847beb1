"""ament_python package rebar_planner: node executables go to lib/rebar_planner (see setup.cfg)."""

from glob import glob

from setuptools import find_packages, setup

PACKAGE = "rebar_planner"

# One console entry point per node executable, plus the `rebar` command.
ENTRY_POINTS = [
    "grid_map = rebar_planner.nodes.grid_map:main",
    "recorder = rebar_planner.nodes.recorder:main",
    "player = rebar_planner.nodes.player:main",
    "torso_planner = rebar_planner.nodes.torso_planner:main",
    "contact_planner = rebar_planner.nodes.contact_planner:main",
    "sim = rebar_planner.nodes.sim:main",
    "controller = rebar_planner.nodes.controller:main",
    "to_server = rebar_planner.nodes.to_server:main",
    "rebar = rebar_planner.cli:main",
]


def config_files(pattern: str) -> list[str]:
    return sorted(glob(pattern))


setup(
    name=PACKAGE,
    version="0.1.0",
    packages=find_packages(include=[PACKAGE, f"{PACKAGE}.*"]),
    data_files=[
        ("share/ament_index/resource_index/packages", [f"resource/{PACKAGE}"]),
        (f"share/{PACKAGE}", ["package.xml"]),
        (f"share/{PACKAGE}/config/grids", config_files("config/grids/*.yaml")),
        (f"share/{PACKAGE}/config/robot", config_files("config/robot/*.yaml")),
        (f"share/{PACKAGE}/config/params", config_files("config/params/*.yaml")),
        (f"share/{PACKAGE}/config/profiles/realistic", config_files("config/profiles/realistic/*.yaml")),
        (f"share/{PACKAGE}/config/foxglove", config_files("config/foxglove/*.json")),
        (f"share/{PACKAGE}/launch", config_files("launch/*.launch.py")),
    ],
    install_requires=["setuptools"],
    zip_safe=False,
    maintainer="rebar_planner developers",
    maintainer_email="engineering@rebar-planner.dev",
    description="Experience-informed quadruped locomotion planning across rebar grids (ROS 2 Jazzy).",
    license="Apache-2.0",
    entry_points={"console_scripts": ENTRY_POINTS},
)
