"""Write a simulated run as a log plus its ``<stem>.truth.json``."""

from __future__ import annotations

import os
from pathlib import Path

from fdi_replay.io.writers import JointLog
from fdi_replay.sim.simulate import SimResult
from fdi_replay.sim.truth import truth_json, truth_path

__all__ = ["TRUTH_METADATA", "joint_log", "write_sim_log"]

#: name of the MCAP metadata record holding the truth JSON (key ``"json"``)
TRUTH_METADATA = "fdi_replay.truth"


def joint_log(result: SimResult) -> JointLog:
    """The log content of a run: measured positions and commanded torques."""
    return JointLog(
        t_ns=result.t_ns,
        joint_names=result.joint_names,
        positions=result.q_meas,
        efforts=result.u_cmd,
    )


def write_sim_log(
    result: SimResult,
    path: str | os.PathLike[str],
    fmt: str | None = None,
    *,
    compress_file: bool = False,
) -> tuple[Path, Path]:
    """Write ``result`` to ``path`` (format from suffix or ``fmt``) and its truth file.

    MCAP files also carry the truth as metadata record ``fdi_replay.truth``.
    Returns ``(log_path, truth_path)``.
    """
    from fdi_replay.atomic import atomic_write_text
    from fdi_replay.io.writers import format_for_path, write_log

    kind = format_for_path(path, fmt)
    text = truth_json(result, Path(path).name)
    out = write_log(
        path,
        joint_log(result),
        kind,
        metadata={TRUTH_METADATA: {"json": text}},
        compress_file=compress_file,
    )
    tpath = truth_path(out)
    atomic_write_text(tpath, text)
    return out, tpath
