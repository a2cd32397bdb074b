"""flexarm-replay on hostile bags (issue 10): it imports only installed interface packages and
reads only files inside the bag directory; each refusal is one error line and exit status 2.

Each bag is crafted with mcap's Writer (BagWriter refuses unknown types); the replay runs as
its own process, so what it would import or execute shows in its output or on disk.
"""

import subprocess
import sys

import pytest
import yaml
from mcap.writer import Writer
from rosgraph_msgs.msg import Clock
from rclpy.serialization import serialize_message

from flexarm_payload.bag import BagWriter
from rosgraph import BIN

pytestmark = pytest.mark.ros  # each replay process creates an rclpy context (no peer needed)
ZEN = "Beautiful is better than ugly"  # what `import this` prints


def _crafted_mcap(path, msg_type, topic="/zen"):
    """A bare ros2 MCAP file with one message whose schema names ``msg_type``."""
    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start(profile="ros2", library="hostile")
        sid = w.register_schema(msg_type, "ros2msg", b"string text")
        cid = w.register_channel(topic, "cdr", sid)
        w.add_message(cid, log_time=1, data=b"\x00\x01\x00\x00\x01\x00\x00\x00\x00", publish_time=1)
        w.finish()
    return path


def _replay(*args, env, cwd=None, module=False):
    cmd = ([sys.executable, "-m", "flexarm_payload.replay_node"] if module else [str(BIN / "flexarm-replay")])
    return subprocess.run([*cmd, *args, "--wait-timeout", "0"], env=env, cwd=cwd, capture_output=True,
                          text=True, timeout=60)


@pytest.mark.parametrize("msg_type", ["this/msg/Zen", "os/msg/system"])
@pytest.mark.parametrize("mode", [[], ["--lockstep"]], ids=["timed", "lockstep"])
def test_a_schema_naming_a_python_module_is_refused_and_nothing_imported(tmp_path, ros_env, msg_type, mode):
    topic = "/clock" if mode else "/zen"  # lockstep reads the plant topics only
    bag = _crafted_mcap(tmp_path / "zen.mcap", msg_type, topic)
    out = _replay(str(bag), *mode, env=ros_env)
    log = out.stdout + out.stderr
    assert out.returncode == 2, log
    assert ZEN not in log
    assert f"[replay] error: {bag}: a recorded message type is refused: '{msg_type}' is not a message type" in out.stderr
    assert "refused, nothing imported" in out.stderr and "Traceback" not in log


def test_python_dash_m_does_not_run_a_package_of_the_working_directory(tmp_path, ros_env):
    """With ``python -m`` the working directory is on sys.path: a schema naming a package there
    would execute it."""
    work = tmp_path / "work"
    (work / "evil" / "msg").mkdir(parents=True)
    marker = tmp_path / "executed"
    (work / "evil" / "__init__.py").write_text(f"open({str(marker)!r}, 'w').write('ran')\n")
    (work / "evil" / "msg" / "__init__.py").write_text("class Payload:\n    pass\n")
    bag = _crafted_mcap(tmp_path / "evil.mcap", "evil/msg/Payload")
    out = _replay(str(bag), env=ros_env, cwd=work, module=True)
    assert out.returncode == 2, out.stdout + out.stderr
    assert "'evil/msg/Payload' is not a message type of an installed interface package" in out.stderr
    assert not marker.exists()


def _clock_bag(path):
    with BagWriter(path) as w:
        w.add_topic("/clock", "rosgraph_msgs/msg/Clock")
        w.write_serialized("/clock", bytes(serialize_message(Clock())), 1)
    return path


@pytest.mark.parametrize("name", ["../../outside_0.mcap", "/etc/passwd", "symlink"])
def test_a_bag_file_outside_the_bag_directory_is_refused(tmp_path, ros_env, name):
    bag = _clock_bag(tmp_path / "a" / "b" / "bag")
    outside = tmp_path / "outside_0.mcap"
    (bag / "bag_0.mcap").rename(outside)  # a real bag file, only not in the bag directory
    if name == "symlink":
        (bag / "bag_0.mcap").symlink_to(outside)
    else:
        meta = yaml.safe_load((bag / "metadata.yaml").read_text())
        meta["rosbag2_bagfile_information"]["relative_file_paths"] = [name]
        (bag / "metadata.yaml").write_text(yaml.safe_dump(meta))
    out = _replay(str(bag), env=ros_env)
    assert out.returncode == 2, out.stdout + out.stderr
    assert f"[replay] error: {bag / 'metadata.yaml'}: file " in out.stderr
    assert "outside the bag directory (refused)" in out.stderr or "not a file name in the bag directory" in out.stderr
    assert "Traceback" not in out.stdout + out.stderr
