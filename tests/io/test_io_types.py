"""Custom message types: definitions carried by the log or given with --msg-dir; CLI options."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from logfixtures import JS
from mcap.writer import Writer
from rosbags.typesys import Stores, get_types_from_msg, get_typestore

from fdi_replay.errors import TopicError, UsageError
from fdi_replay.io import SignalOptions, load_signals

CMD_DEF = "string label\nfloat64[] torque\n"
T0 = 1_000_000_000_000


def write_custom(path: Path, *, carry_definition: bool) -> Path:
    ts = get_typestore(Stores.ROS2_HUMBLE)
    ts.register(get_types_from_msg(CMD_DEF, "my_robot/msg/Cmd"))
    cmd_t = ts.types["my_robot/msg/Cmd"]
    js_def, _ = ts.generate_msgdef("sensor_msgs/msg/JointState", ros_version=2)
    from logfixtures import to_message

    with open(path, "wb") as fh:
        w = Writer(fh)
        w.start()
        s_js = w.register_schema("sensor_msgs/msg/JointState", "ros2msg", js_def.encode())
        if carry_definition:
            s_cmd = w.register_schema("my_robot/msg/Cmd", "ros2msg", CMD_DEF.encode())
        else:
            s_cmd = w.register_schema("my_robot/msg/Cmd", "", b"")
        c_js = w.register_channel("/joint_states", "cdr", s_js)
        c_cmd = w.register_channel("/arm/cmd", "cdr", s_cmd)
        for k in range(50):
            t = T0 + k * 2_000_000
            js = JS(t, ("joint1", "joint2"), position=(0.01 * k, 0.02 * k), stamp_ns=t)
            w.add_message(
                c_js,
                t,
                bytes(ts.serialize_cdr(to_message(ts, js), "sensor_msgs/msg/JointState")),
                t,
            )
            cmd = cmd_t(label="x", torque=np.array([0.5 * k, -0.5 * k]))
            w.add_message(c_cmd, t, bytes(ts.serialize_cdr(cmd, "my_robot/msg/Cmd")), t)
        w.finish()  # type: ignore[no-untyped-call]
    return path


def test_definition_carried_by_the_log(tmp_path: Path) -> None:
    p = write_custom(tmp_path / "x.mcap", carry_definition=True)
    sig = load_signals(p, SignalOptions(command_topic="/arm/cmd.torque"))
    np.testing.assert_array_equal(sig.u[:, 0], 0.5 * np.arange(50))
    np.testing.assert_array_equal(sig.u[:, 1], -0.5 * np.arange(50))


def test_definition_from_msg_dir(tmp_path: Path) -> None:
    p = write_custom(tmp_path / "x.mcap", carry_definition=False)
    opts = SignalOptions(command_topic="/arm/cmd.torque")
    with pytest.raises(TopicError, match="--msg-dir"):
        load_signals(p, opts)
    msg_dir = tmp_path / "msgs"
    (msg_dir / "my_robot" / "msg").mkdir(parents=True)
    (msg_dir / "my_robot" / "msg" / "Cmd.msg").write_text(CMD_DEF)
    opts.msg_dir = msg_dir
    sig = load_signals(p, opts)
    np.testing.assert_array_equal(sig.u[:, 0], 0.5 * np.arange(50))


def test_field_that_does_not_exist(tmp_path: Path) -> None:
    p = write_custom(tmp_path / "x.mcap", carry_definition=True)
    with pytest.raises(TopicError, match="no field 'effort'"):
        load_signals(p, SignalOptions(command_topic="/arm/cmd.effort"))
    with pytest.raises(TopicError, match="not numeric"):
        load_signals(p, SignalOptions(command_topic="/arm/cmd.label"))


def test_signal_options_take_what_a_config_or_command_line_gives() -> None:
    opts = SignalOptions(
        joints="a,b",  # type: ignore[arg-type]
        joint_map="a=joint1, b=joint2",  # type: ignore[arg-type]
        command_joint_order=["b", "a"],  # type: ignore[arg-type]
        time_base="log",
        rate_hz=500.0,
    )
    opts.validate()
    assert opts.joints == ("a", "b") and opts.joint_map == {"a": "joint1", "b": "joint2"}
    assert opts.command_joint_order == ("b", "a")
    with pytest.raises(UsageError, match="--start"):
        SignalOptions(start_s=3.0, end_s=2.0).validate()
    with pytest.raises(UsageError, match="MODEL=LOG"):
        SignalOptions(joint_map="a:b")  # type: ignore[arg-type]
