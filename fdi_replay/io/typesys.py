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
        #: (encoding, type) -> "" or the field path of a sequence of zero-size elements
        self._unbounded: dict[tuple[str, str], str] = {}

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
            except RecursionError:
                raise LogReadError(f"a JSON {msgtype} message is nested too deeply") from None
            except json.JSONDecodeError as err:
                raise LogReadError(
                    f"a JSON {msgtype} message is malformed: {err.msg} at byte {err.pos}"
                ) from None
            except (UnicodeDecodeError, ValueError) as err:  # e.g. an integer of 5000 digits
                text = str(err).split(";")[0][:100]
                raise LogReadError(f"a JSON {msgtype} message is malformed: {text}") from None
        if encoding not in ("cdr", "ros1"):
            raise TopicError(
                f"message encoding {encoding!r} of {msgtype} is not supported "
                "(supported: cdr, ros1, json)"
            )
        name = self.ensure_type(encoding, msgtype, msgdef)
        store = self._store(encoding)
        bad = self._unbounded.get((encoding, name))
        if bad is None:
            bad = self._unbounded[(encoding, name)] = _zero_size_sequence(store, name, encoding)
        if bad:  # a count of 2**32 such elements costs no bytes but four billion steps
            raise LogReadError(
                f"{msgtype} has a variable-length array of zero-size elements ({bad}); "
                "its messages cannot be decoded within a bounded time"
            )
        try:
            if encoding == "ros1":
                return store.deserialize_ros1(bytes(data), name)
            return store.deserialize_cdr(bytes(data), name)
        except Exception as err:  # malformed bytes: rosbags raises struct/Index/Value errors
            raise LogReadError(f"a {msgtype} message cannot be decoded ({err})") from None


_PRIMITIVE_BYTES = {
    "bool": 1, "byte": 1, "char": 1, "int8": 1, "uint8": 1, "octet": 1,
    "int16": 2, "uint16": 2, "int32": 4, "uint32": 4, "float32": 4,
    "int64": 8, "uint64": 8, "float64": 8, "string": 4, "wstring": 4,
    "time": 8, "duration": 8,
}  # fmt: skip


def _zero_size_sequence(store: Any, name: str, encoding: str) -> str:
    """The path of a variable-length array whose elements may take no bytes, or ""."""
    sizes: dict[str, int] = {}

    def node_size(node: Any, path: str, found: list[str], depth: int) -> int:
        kind, desc = int(node[0]), node[1]
        if kind == 1:  # BASE: (type name, string bound)
            return _PRIMITIVE_BYTES.get(str(desc[0]), 1)
        if kind == 2:  # NAME: a nested message
            return type_size(str(desc), path, found, depth + 1)
        elem, count = desc
        inner = node_size(elem, path + "[]", found, depth)
        if kind == 3:  # ARRAY of fixed length
            return inner * int(count)
        if inner == 0 and not found:  # SEQUENCE of zero-size elements
            found.append(path + "[]")
        return 4

    def type_size(tname: str, path: str, found: list[str], depth: int) -> int:
        if tname in sizes:
            return sizes[tname]
        if depth > 64 or tname not in store.fielddefs:
            return 1
        total = 0
        for fname, node in store.fielddefs[tname][1]:
            if encoding == "ros1" and fname == "structure_needs_at_least_one_member":
                continue  # rosbags' stand-in for an empty ROS 1 message: no bytes
            total += node_size(node, f"{path}.{fname}" if path else fname, found, depth)
        sizes[tname] = total
        return total

    found: list[str] = []
    type_size(name, "", found, 0)
    return found[0] if found else ""
