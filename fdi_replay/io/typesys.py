"""Generic message decoding: rosbags type stores, definitions carried by the log, ``--msg-dir``.

Definitions are looked up in this order: the standard rosbags store for the
encoding (ROS 2 Humble for CDR, Noetic for ROS 1), definitions the log carries
(MCAP schema, ROS 1 connection header), then ``.msg`` files in the user's
``msg_dir`` (``pkg/msg/Name.msg`` or ``pkg/Name.msg``). JSON messages are parsed
with :func:`json.loads` into plain dicts. Nothing from a log is evaluated.
"""

from __future__ import annotations

import json
import re
from pathlib import Path
from typing import Any

from fdi_replay.errors import LogReadError, TopicError

__all__ = ["Decoder", "get_field", "normalize_msgtype"]

_SEP = re.compile(r"^={10,}\s*$", re.MULTILINE)


def normalize_msgtype(msgtype: str) -> str:
    """``pkg/Name`` -> ``pkg/msg/Name`` (rosbags' spelling)."""
    parts = msgtype.strip().split("/")
    if len(parts) == 2:
        return f"{parts[0]}/msg/{parts[1]}"
    return msgtype.strip()


def short_msgtype(msgtype: str) -> str:
    """``pkg/msg/Name`` -> ``pkg/Name``."""
    parts = msgtype.split("/")
    if len(parts) == 3 and parts[1] == "msg":
        return f"{parts[0]}/{parts[2]}"
    return msgtype


def get_field(obj: Any, name: str) -> Any:
    """Attribute of a decoded message, or key of a JSON dict."""
    if isinstance(obj, dict):
        if name in obj:
            return obj[name]
        raise KeyError(name)
    if not hasattr(obj, name) or name.startswith("_"):
        raise KeyError(name)
    return getattr(obj, name)


class Decoder:
    """Decode raw messages of one log (one instance per reader)."""

    def __init__(self, msg_dir: str | Path | None = None) -> None:
        self.msg_dir = Path(msg_dir) if msg_dir is not None else None
        self._stores: dict[str, Any] = {}
        self._failed: set[tuple[str, str]] = set()

    def _store(self, encoding: str) -> Any:
        if encoding not in self._stores:
            from rosbags.typesys import Stores, get_typestore

            which = Stores.ROS1_NOETIC if encoding == "ros1" else Stores.ROS2_HUMBLE
            self._stores[encoding] = get_typestore(which)
        return self._stores[encoding]

    def ensure_type(self, encoding: str, msgtype: str, msgdef: str = "") -> str:
        """Make ``msgtype`` known to the store for ``encoding``; return its rosbags name."""
        name = normalize_msgtype(msgtype)
        store = self._store(encoding)
        if name in store.fielddefs:
            return name
        key = (encoding, name)
        if key in self._failed:
            raise TopicError(self._missing_text(msgtype))
        from rosbags.typesys import get_types_from_msg

        for text in (msgdef, self._from_msg_dir(name)):
            if not text:
                continue
            try:
                types: dict[str, Any] = {}
                blocks = _SEP.split(text)
                main_name = name
                for i, block in enumerate(blocks):
                    body = block.strip("\n")
                    block_name = main_name
                    if i > 0:
                        first, _, rest = body.partition("\n")
                        if not first.startswith("MSG:"):
                            continue
                        block_name = normalize_msgtype(first[4:].strip())
                        body = rest
                    if block_name in ("roslib/msg/Header",):  # old ROS 1 spelling
                        block_name = "std_msgs/msg/Header"
                    body = body.replace("roslib/Header", "std_msgs/Header")
                    if block_name in store.fielddefs:
                        continue
                    types.update(get_types_from_msg(body, block_name))
                store.register(types)
            except Exception:  # rosbags raises many kinds on a bad definition
                continue
            if name in store.fielddefs:
                return name
        self._failed.add(key)
        raise TopicError(self._missing_text(msgtype))

    def _missing_text(self, msgtype: str) -> str:
        return (
            f"no message definition for {msgtype!r}: not a standard type and not carried by "
            "the log; pass --msg-dir FOLDER with its .msg files"
        )

    def _from_msg_dir(self, name: str) -> str:
        if self.msg_dir is None:
            return ""
        pkg, _, short = name.partition("/msg/")
        for cand in (
            self.msg_dir / pkg / "msg" / f"{short}.msg",
            self.msg_dir / pkg / f"{short}.msg",
            self.msg_dir / f"{short}.msg",
        ):
            if cand.is_file():
                return cand.read_text(encoding="utf-8", errors="replace")
        return ""

    def decode(self, encoding: str, msgtype: str, data: bytes, msgdef: str = "") -> Any:
        """Decode one message; raise LogReadError if its bytes are malformed."""
        if encoding == "json":
            try:
                return json.loads(bytes(data).decode("utf-8"))
            except (UnicodeDecodeError, json.JSONDecodeError) as err:
                raise LogReadError(f"a JSON {msgtype} message is malformed: {err}") from None
        if encoding not in ("cdr", "ros1"):
            raise TopicError(
                f"message encoding {encoding!r} of {msgtype} is not supported "
                "(supported: cdr, ros1, json)"
            )
        name = self.ensure_type(encoding, msgtype, msgdef)
        store = self._store(encoding)
        try:
            if encoding == "ros1":
                return store.deserialize_ros1(bytes(data), name)
            return store.deserialize_cdr(bytes(data), name)
        except Exception as err:  # malformed bytes: rosbags raises struct/Index/Value errors
            raise LogReadError(f"a {msgtype} message cannot be decoded ({err})") from None
