"""The shipped full message definitions (msg_schemas/ and the package data) are what the
installed ROS 2 interface packages say, in rosbag2's concatenated format."""
from __future__ import annotations

import json
from pathlib import Path

import pytest

from maglev_guideway.bag import msgdefs
from maglev_guideway.bag.msgdefs import (
    DELIMITER,
    SHIPPED_TYPES,
    definition_filename,
    generate_definition,
    generate_type_hash,
    get_definition,
    split_definition,
)

ROOT = Path(__file__).resolve().parents[1]
SCHEMAS = ROOT / "msg_schemas"
PKG_DATA = ROOT / "maglev_guideway" / "bag" / "definitions"


def _ros_interfaces_installed() -> bool:
    try:
        generate_definition("builtin_interfaces/msg/Time")
        return True
    except msgdefs.DefinitionNotFoundError:
        return False


needs_ros_share = pytest.mark.skipif(
    not _ros_interfaces_installed(),
    reason="no installed ROS 2 interface .msg files (share/<pkg>/msg) to compare with")


@pytest.mark.parametrize("type_name", SHIPPED_TYPES)
def test_files_are_shipped_in_both_places_and_equal(type_name: str) -> None:
    a = (SCHEMAS / definition_filename(type_name)).read_bytes()
    b = (PKG_DATA / definition_filename(type_name)).read_bytes()
    assert a == b, "msg_schemas/ and maglev_guideway/bag/definitions/ differ; run " \
        "python -m maglev_guideway.bag.gen_definitions --write"


@needs_ros_share
@pytest.mark.parametrize("type_name", SHIPPED_TYPES)
def test_shipped_file_equals_installed_interfaces(type_name: str) -> None:
    expected = generate_definition(type_name).encode()
    assert (SCHEMAS / definition_filename(type_name)).read_bytes() == expected


@needs_ros_share
def test_check_script_passes() -> None:
    assert msgdefs.main(["--check"]) == 0


@needs_ros_share
def test_type_hashes_match_installed_json() -> None:
    shipped = json.loads((PKG_DATA / "type_hashes.json").read_text())
    for t in SHIPPED_TYPES:
        h = generate_type_hash(t)
        assert h.startswith("RIHS01_")
        assert shipped[t] == h


def test_format_is_rosbag2s() -> None:
    text = get_definition("sensor_msgs/msg/JointState").text
    parts = split_definition("sensor_msgs/msg/JointState", text)
    # top level first without delimiter, then sorted-set depth-first dependencies
    assert list(parts) == ["sensor_msgs/msg/JointState", "std_msgs/msg/Header",
                           "builtin_interfaces/msg/Time"]
    assert "\n" + DELIMITER + "MSG: std_msgs/Header\n" in text
    assert "\n" + DELIMITER + "MSG: builtin_interfaces/Time\n" in text
    assert text.startswith("# This is a message that holds data")
    assert "float64[] effort" in parts["sensor_msgs/msg/JointState"]


def test_marker_array_dependencies() -> None:
    parts = split_definition("visualization_msgs/msg/MarkerArray",
                             get_definition("visualization_msgs/msg/MarkerArray").text)
    for dep in ("visualization_msgs/msg/Marker", "geometry_msgs/msg/Pose",
                "geometry_msgs/msg/Point", "std_msgs/msg/ColorRGBA",
                "builtin_interfaces/msg/Duration", "sensor_msgs/msg/CompressedImage",
                "visualization_msgs/msg/MeshFile", "visualization_msgs/msg/UVCoordinate"):
        assert dep in parts
    assert len(parts) == len(set(parts))  # each dependency once


def test_get_definition_uses_package_data_and_accepts_short_names() -> None:
    d = get_definition("rosgraph_msgs/Clock")
    assert d.type_name == "rosgraph_msgs/msg/Clock"
    assert d.encoding == "ros2msg"
    assert "package data" in d.source
    assert d.type_hash.startswith("RIHS01_")


@pytest.mark.parametrize("type_name", SHIPPED_TYPES)
def test_definitions_parse_in_mcap_ros2_and_rosbags(type_name: str) -> None:
    from mcap_ros2._dynamic import generate_dynamic
    from rosbags.typesys import Stores, get_typestore, get_types_from_msg

    text = get_definition(type_name).text
    assert type_name in generate_dynamic(type_name, text)
    store = get_typestore(Stores.EMPTY)
    store.register(get_types_from_msg(text, type_name))
    assert type_name in store.fielddefs


@needs_ros_share
def test_unshipped_type_is_generated_from_installed_files() -> None:
    d = get_definition("geometry_msgs/msg/PoseStamped")
    assert d.source.startswith("generated")
    assert "MSG: geometry_msgs/Pose" in d.text


def test_unknown_type_raises_clearly() -> None:
    with pytest.raises(msgdefs.DefinitionNotFoundError, match="no_such_msgs"):
        get_definition("no_such_msgs/msg/Nothing")
    with pytest.raises(ValueError):
        get_definition("JointState")


def test_runtime_lookup_falls_back_to_share_then_source_tree(
        tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """Without package data (a broken install), an install prefix's
    share/maglev_guideway/msg_schemas (colcon's data_files) is used, then the source tree."""
    t = "rosgraph_msgs/msg/Clock"
    share = tmp_path / "prefix" / "share" / "maglev_guideway" / "msg_schemas"
    share.mkdir(parents=True)
    (share / definition_filename(t)).write_bytes((SCHEMAS / definition_filename(t)).read_bytes())
    monkeypatch.setattr(msgdefs, "_read_package_data", lambda name: None)
    monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "prefix"))
    get_definition.cache_clear()
    try:
        d = get_definition(t)
        assert d.source == str(share / definition_filename(t))
        assert d.text == (SCHEMAS / definition_filename(t)).read_text()
        monkeypatch.setenv("AMENT_PREFIX_PATH", str(tmp_path / "elsewhere"))
        get_definition.cache_clear()
        assert get_definition(t).source == str(SCHEMAS / definition_filename(t))
    finally:
        get_definition.cache_clear()


def test_setup_py_ships_the_definitions_as_package_data(tmp_path: Path) -> None:
    """A build (what a wheel and colcon install) carries maglev_guideway/bag/definitions/."""
    import shutil
    import subprocess
    import sys

    src = tmp_path / "src"
    src.mkdir()
    for name in ("setup.py", "setup.cfg", "package.xml"):
        shutil.copy(ROOT / name, src / name)
    for name in ("resource", "config", "msg_schemas", "maglev_guideway"):
        if (ROOT / name).exists():
            shutil.copytree(ROOT / name, src / name,
                            ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    out = subprocess.run([sys.executable, "setup.py", "-q", "build", "--build-base",
                          str(tmp_path / "build")], cwd=src, capture_output=True, text=True,
                         timeout=300)
    assert out.returncode == 0, out.stderr[-2000:]
    # build/lib, or build/lib.<platform> for a package with an extension module (the kernels).
    libs = sorted((tmp_path / "build").glob("lib*"))
    assert len(libs) == 1, libs
    built = libs[0] / "maglev_guideway" / "bag" / "definitions"
    assert list((libs[0] / "maglev_guideway" / "model").glob("_kernels*.so")), "the model's kernels were not built"
    for t in SHIPPED_TYPES:
        assert (built / definition_filename(t)).is_file(), \
            f"{built / definition_filename(t)} missing: setup.py needs package_data " \
            '"bag/definitions/*.msg" and "bag/definitions/*.json"'
    assert (built / "type_hashes.json").is_file()
