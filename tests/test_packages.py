"""The packages as a ROS maintainer meets them: every import declared in package.xml (by its
rosdep key) or named as a pip requirement, no module importing itself in a circle, and
nothing in the repository pointing outside it. No ROS needed: the source files are read."""

from __future__ import annotations

import ast
import re
import subprocess
import sys
from pathlib import Path

import pytest
from catkin_pkg.package import parse_package

ROOT = Path(__file__).resolve().parents[1]
SRC = ROOT / "ros2_ws" / "src"
PACKAGES = sorted(p.parent.name for p in SRC.glob("irb1200_*/package.xml"))
# import name -> rosdep key, for what is not a ROS package of the same name
ROSDEP_KEYS = {
    "numpy": "python3-numpy",
    "yaml": "python3-yaml",
    "matplotlib": "python3-matplotlib",
    "mpl_toolkits": "python3-matplotlib",
    "PIL": "python3-pil",
    "pinocchio": "pinocchio",
    "coal": "coal",
}
ROS_PACKAGES = {"rclpy", "rcl_interfaces", "builtin_interfaces", "ament_index_python", "std_msgs", "sensor_msgs",
                "geometry_msgs", "trajectory_msgs", "rosgraph_msgs", "diagnostic_msgs", "tf2_msgs",
                "visualization_msgs", "rosidl_generator_py", "launch", "launch_ros", "launch_yaml", *PACKAGES}
# what `ros2 launch` needs for a YAML launch file's tags (arg, let, node): no import says it
YAML_LAUNCH = {"launch", "launch_ros", "launch_yaml"}
# no rosdep key: requirements-pip.txt (what pip adds to a ROS 2 install) and the README name them
PIP_ONLY = {"mcap": "mcap", "zstandard": "zstandard", "dask": "dask", "distributed": "distributed",
            "foxglove": "foxglove-sdk", "toppra": "toppra"}


def modules(package: str) -> dict[str, Path]:
    """Dotted module name -> file, for every module of a package."""
    base = SRC / package
    out = {}
    for path in sorted((base / package).rglob("*.py")):
        parts = list(path.relative_to(base).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts.pop()
        out[".".join(parts)] = path
    return out


def imports(name: str, path: Path) -> set[str]:
    """Every module a file imports, anywhere in it (function-level imports too), as absolute names."""
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    found = set()
    for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
        if isinstance(node, ast.Import):
            found |= {alias.name for alias in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join(anchor + ([node.module] if node.module else []))
            found.add(base)
            found |= {f"{base}.{alias.name}" for alias in node.names}
    return found


def launch_files(package: str, kind: str) -> list[Path]:
    """A package's launch files of one kind (py, yaml), which `ros2 launch` runs from its share."""
    return sorted((SRC / package / "launch").glob(f"*.launch.{kind}"))


ALL_MODULES = {name: path for pkg in PACKAGES for name, path in modules(pkg).items()}


@pytest.mark.parametrize("package", PACKAGES)
def test_every_import_is_a_declared_dependency(package):
    manifest = parse_package(str(SRC / package / "package.xml"))
    declared = {d.name for d in manifest.exec_depends + manifest.build_export_depends + manifest.build_depends}
    needed = dict.fromkeys(YAML_LAUNCH, "launch/*.launch.yaml") if launch_files(package, "yaml") else {}
    sources = [*modules(package).items(), *((f"{package}.launch", path) for path in launch_files(package, "py"))]
    for name, path in sources:
        for module in imports(name, path):
            top = module.split(".")[0]
            if top in sys.stdlib_module_names or top == package or top in PIP_ONLY:
                continue
            assert top in ROSDEP_KEYS or top in ROS_PACKAGES, f"{path.name} imports {top}: which rosdep key is it?"
            needed.setdefault(ROSDEP_KEYS.get(top, top), path.name)
    missing = {key: where for key, where in needed.items() if key not in declared}
    assert not missing, f"{package}/package.xml lacks <exec_depend> for {missing}"
    unused = declared - set(needed)
    assert not unused, f"{package}/package.xml declares what no module imports: {unused}"


def test_what_has_no_rosdep_key_is_a_pip_requirement_the_readme_names():
    requirements = (ROOT / "requirements-pip.txt").read_text()
    readme = (ROOT / "README.md").read_text()
    for module, dist in PIP_ONLY.items():
        used = [name for name, path in ALL_MODULES.items() if any(m.split(".")[0] == module
                                                                   for m in imports(name, path))]
        assert used, f"{module} is listed as a pip requirement but nothing imports it"
        assert f"\n{dist}==" in requirements, f"{dist} is not pinned in requirements-pip.txt"
        assert f"`{dist}`" in readme, f"the README does not name {dist} as a pip requirement"


def test_no_module_imports_itself_in_a_circle():
    edges = {name: {m for m in imports(name, path) if m in ALL_MODULES and m != name}
             for name, path in ALL_MODULES.items()}
    # a package's __init__ is imported with any of its modules: not an edge of its own
    edges = {name: {m for m in targets if not name.startswith(m + ".")} for name, targets in edges.items()}
    state: dict[str, int] = {}
    path: list[str] = []

    def visit(name: str) -> None:
        state[name] = 1
        path.append(name)
        for target in sorted(edges[name]):
            if state.get(target) == 1:
                cycle = path[path.index(target):] + [target]
                pytest.fail("import circle: " + " -> ".join(cycle))
            if target not in state:
                visit(target)
        path.pop()
        state[name] = 2

    for name in sorted(edges):
        if name not in state:
            visit(name)


def test_nothing_in_the_repository_points_outside_it():
    tracked = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=True).stdout.split()
    offenders = []
    for rel in tracked:
        path = ROOT / rel
        if not path.is_file() or path.suffix in {".png", ".gif", ".mcap"} or rel == "tests/test_packages.py":
            continue
        text = path.read_text(encoding="utf-8", errors="replace")
        if "../shared" in text or re.search(r"\bDESIGN\b", text):
            offenders.append(rel)
    assert not offenders, f"these point at a design outside the repository (docs/design.md is ours): {offenders}"


def package_dependencies(package: str) -> set[str]:
    """The project's packages a package's manifest depends on."""
    manifest = parse_package(str(SRC / package / "package.xml"))
    return {d.name for d in manifest.exec_depends} & set(PACKAGES)


def test_the_plumbing_carries_no_model_and_the_recorder_and_the_live_view_no_control():
    """The ROS plumbing (topics, QoS, CDR, the bus, the node runner) stands below every model:
    the bag and the live view reach it without the control package and Pinocchio."""
    assert package_dependencies("irb1200_plumbing") == set()
    plumbing_imports = {m.split(".")[0] for name, path in modules("irb1200_plumbing").items()
                        for m in imports(name, path)}
    assert not plumbing_imports & {"pinocchio", "coal", "irb1200_description", "irb1200_control"}
    for package in ("irb1200_bag", "irb1200_foxglove"):
        assert "irb1200_control" not in package_dependencies(package), package
    for package in set(PACKAGES) - {"irb1200_plumbing", "irb1200_description"}:
        assert "irb1200_plumbing" in package_dependencies(package), package


def test_the_readme_is_a_two_minute_page():
    """The README is for users: what it is, how to run it, what they will see; the manuals
    live in docs/."""
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) <= 200, f"README.md has {len(lines)} lines: move a manual to docs/"
