"""Writing TOML values (the standard library reads TOML but does not write it).

Used for the settings snippet of a report and for identified robot files; every
string is escaped as a TOML basic string, since paths and names may come from a log.
"""

from __future__ import annotations

import math
import re
from collections.abc import Mapping

__all__ = ["toml_key", "toml_string", "toml_value"]


def toml_string(s: str) -> str:
    """A TOML basic string with quotes, backslashes and control characters escaped
    (a lone surrogate, as a file name may carry, becomes U+FFFD)."""
    out = ['"']
    for ch in s:
        o = ord(ch)
        if ch == '"':
            out.append('\\"')
        elif ch == "\\":
            out.append("\\\\")
        elif ch == "\n":
            out.append("\\n")
        elif ch == "\t":
            out.append("\\t")
        elif o < 0x20 or o == 0x7F:
            out.append(f"\\u{o:04X}")
        elif 0xD800 <= o <= 0xDFFF:
            out.append("\\uFFFD")
        else:
            out.append(ch)
    out.append('"')
    return "".join(out)


def toml_key(k: object) -> str:
    """A bare key where TOML allows one, else a quoted key."""
    s = str(k)
    return s if re.fullmatch(r"[A-Za-z0-9_\-]+", s) else toml_string(s)


def toml_value(v: object) -> str:
    """A TOML value: booleans, numbers (nan/inf too), strings, arrays, inline tables;
    ``None`` becomes an empty string, anything else its ``str``."""
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        return repr(v)
    if isinstance(v, str):
        return toml_string(v)
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    if isinstance(v, Mapping):
        if not v:
            return "{}"
        return "{ " + ", ".join(f"{toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    if v is None:
        return toml_string("")
    return toml_string(str(v))
