"""Time-series exports: CSV, Parquet and MCAP (``--export FILE``).

Table columns (CSV/Parquet), stable across versions; ``<j>`` is a joint name:

========================  ====================================================
``t_s``                   seconds from the first sample
``t_ns``                  absolute time stamp [ns] (as in the log)
``q_<j>``                 joint position [rad]
``qd_<j>``                velocity estimated from positions [rad/s]
``u_<j>``                 commanded torque [N·m]
``r_<j>``                 residual [N·m]
``rf_<j>``                residual as thresholded (filtered), when detection filters
``h_<j>``                 fault threshold [N·m] (may vary in time)
``hw_<j>``                warning threshold [N·m]
``theta_<j>_<param>``     per-joint parameter copy (adapt-and-detect)
``theta_<param>``         shared parameter estimate (adaptive scheme)
========================  ====================================================

The residual columns belong to the primary scheme (adapt-and-detect when it was
run, else the only one); further schemes add the same columns prefixed by
``<scheme>/`` (e.g. ``nominal/r_joint1``).

MCAP: JSON-encoded messages with JSON schemas, stamped with the log's own time
so they line up with the original log in Foxglove or PlotJuggler. Topics:
``/fdi_replay/joint_states`` (name, position, velocity, effort),
``/fdi_replay/<scheme>/residual`` (name, r, r_filtered, threshold_fault,
threshold_warning, plus ``joints.<j>.r`` etc. for plotting by name),
``/fdi_replay/<scheme>/theta`` (name, value, ratio = θ̂/θ̂(0)) and
``/fdi_replay/<scheme>/events`` (one message per event at its start).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray

if TYPE_CHECKING:
    import pandas as pd

from fdi_replay.atomic import atomic_path
from fdi_replay.errors import UsageError
from fdi_replay.report.events_json import jsonable
from fdi_replay.report.model import ReportInput
from fdi_replay.results import SchemeOutcome

__all__ = ["EXPORT_SUFFIXES", "export_timeseries", "timeseries_frame"]

EXPORT_SUFFIXES = (".csv", ".parquet", ".mcap")

FloatArray = NDArray[np.float64]


def _on_grid(t_ref: FloatArray, t: FloatArray, y: FloatArray) -> FloatArray:
    if t.shape[0] == t_ref.shape[0]:
        return y
    return np.interp(t_ref, t, y)


def _scheme_columns(
    data: ReportInput, o: SchemeOutcome, t_ref: FloatArray, prefix: str
) -> dict[str, FloatArray]:
    cols: dict[str, FloatArray] = {}
    res = o.result
    det = o.detection
    for j, name in enumerate(res.joint_names):
        cols[f"{prefix}r_{name}"] = _on_grid(t_ref, res.t_s, res.r[:, j])
        if det.r_filtered is not None:
            cols[f"{prefix}rf_{name}"] = _on_grid(t_ref, res.t_s, det.r_filtered[:, j])
        if det.threshold_fault is not None:
            cols[f"{prefix}h_{name}"] = _on_grid(t_ref, res.t_s, det.threshold_fault[:, j])
        if det.threshold_warning is not None:
            cols[f"{prefix}hw_{name}"] = _on_grid(t_ref, res.t_s, det.threshold_warning[:, j])
    for pname in res.theta:
        cols[f"{prefix}theta_{pname.replace('.', '_')}"] = _on_grid(
            t_ref, res.t_s, res.theta_on_samples(pname)
        )
    return cols


def timeseries_frame(data: ReportInput) -> pd.DataFrame:
    """The export table (see module docstring for the columns)."""
    s = data.signals
    t = s.t_s
    cols: dict[str, Any] = {"t_s": t, "t_ns": s.t_ns.astype(np.int64)}
    for j, name in enumerate(s.joint_names):
        cols[f"q_{name}"] = s.q[:, j]
        if s.qd is not None:
            cols[f"qd_{name}"] = s.qd[:, j]
        cols[f"u_{name}"] = s.u[:, j]
    primary = data.primary
    cols.update(_scheme_columns(data, primary, t, ""))
    for o in data.outcomes:
        if o is not primary:
            cols.update(_scheme_columns(data, o, t, f"{o.scheme}/"))
    import pandas as pd  # only an export needs it (0.9 s to import)

    return pd.DataFrame(cols)


def export_timeseries(data: ReportInput, target: str | Path) -> Path:
    """Write the time series to ``target`` (.csv, .parquet or .mcap), atomically."""
    data.require_series(f"--export {target}")
    if data.meta("pieces"):
        from fdi_replay.pieces import EXPORT_REFUSED

        raise UsageError(
            f"--export {target}: {data.log_path.name} was analysed in {data.meta('pieces')} "
            f"pieces, {EXPORT_REFUSED}"
        )
    target = Path(target)
    suffix = target.suffix.lower()
    if suffix not in EXPORT_SUFFIXES:
        raise UsageError(
            f"--export {target}: unknown format {suffix or '(no suffix)'}; "
            f"use a name ending in {', '.join(EXPORT_SUFFIXES)}"
        )
    if target.is_dir():
        raise UsageError(f"--export {target}: is a directory; give a file name")
    if suffix == ".mcap":
        _write_mcap(data, target)
        return target
    frame = timeseries_frame(data)
    with atomic_path(target) as tmp:
        if suffix == ".csv":
            frame.to_csv(tmp, index=False, float_format="%.9g")
        else:
            frame.to_parquet(tmp, index=False)
    return target


def _schema(properties: dict[str, Any], title: str) -> bytes:
    doc: dict[str, Any] = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
    }
    doc.update({"type": "object", "properties": properties})
    return json.dumps(doc).encode("utf-8")


_NUM_ARRAY = {"type": "array", "items": {"type": ["number", "null"]}}
_STR_ARRAY = {"type": "array", "items": {"type": "string"}}


def _num(values: FloatArray) -> list[float | None]:
    return [float(v) if np.isfinite(v) else None for v in values]


def _write_mcap(data: ReportInput, target: Path) -> None:
    from fdi_replay.io.mcap_writer import CompressionType
    from fdi_replay.io.mcap_writer import McapWriter as Writer

    s = data.signals
    names = list(s.joint_names)
    t = s.t_s
    t_ns = s.t_ns.astype(np.int64)
    with atomic_path(target) as tmp, open(tmp, "wb") as fh:
        w = Writer(fh, compression=CompressionType.ZSTD)
        w.start(profile="", library="fdi-replay")
        js_schema = w.register_schema(
            "fdi_replay.JointStates",
            "jsonschema",
            _schema(
                {
                    "name": _STR_ARRAY,
                    "position": _NUM_ARRAY,
                    "velocity": _NUM_ARRAY,
                    "effort": _NUM_ARRAY,
                },
                "joint states (effort = commanded torque)",
            ),
        )
        js_chan = w.register_channel("/fdi_replay/joint_states", "json", js_schema)
        res_schema = w.register_schema(
            "fdi_replay.Residual",
            "jsonschema",
            _schema(
                {
                    "t_s": {"type": "number"},
                    "name": _STR_ARRAY,
                    "r": _NUM_ARRAY,
                    "r_filtered": _NUM_ARRAY,
                    "threshold_fault": _NUM_ARRAY,
                    "threshold_warning": _NUM_ARRAY,
                    "joints": {"type": "object"},
                },
                "residuals [N·m] and thresholds per joint",
            ),
        )
        th_schema = w.register_schema(
            "fdi_replay.Parameters",
            "jsonschema",
            _schema(
                {"name": _STR_ARRAY, "value": _NUM_ARRAY, "ratio": _NUM_ARRAY},
                "parameter estimates; ratio = θ̂(t)/θ̂(0)",
            ),
        )
        ev_schema = w.register_schema(
            "fdi_replay.Event", "jsonschema", _schema({}, "one fault event")
        )
        chans: list[tuple[SchemeOutcome, int, int | None, int]] = []
        for o in data.outcomes:
            base = f"/fdi_replay/{o.scheme}"
            rc = w.register_channel(f"{base}/residual", "json", res_schema)
            tc = w.register_channel(f"{base}/theta", "json", th_schema) if o.result.theta else None
            ec = w.register_channel(f"{base}/events", "json", ev_schema)
            chans.append((o, rc, tc, ec))
        qd = s.qd
        per_scheme = []
        for o, rc, tc, _ec in chans:
            res = o.result
            r = np.column_stack([_on_grid(t, res.t_s, res.r[:, j]) for j in range(len(names))])
            det = o.detection
            extra = {
                key: None
                if arr is None
                else np.column_stack([_on_grid(t, res.t_s, arr[:, j]) for j in range(len(names))])
                for key, arr in (
                    ("r_filtered", det.r_filtered),
                    ("threshold_fault", det.threshold_fault),
                    ("threshold_warning", det.threshold_warning),
                )
            }
            pnames = list(res.theta)
            theta = (
                np.column_stack([_on_grid(t, res.t_s, res.theta_on_samples(p)) for p in pnames])
                if pnames
                else None
            )
            th0 = np.array([res.theta0.get(p, np.nan) for p in pnames], dtype=np.float64)
            per_scheme.append((rc, tc, r, extra, pnames, theta, th0))
        for k in range(s.n_samples):
            stamp = int(t_ns[k])
            msg = {
                "name": names,
                "position": _num(s.q[k]),
                "velocity": _num(qd[k]) if qd is not None else [],
                "effort": _num(s.u[k]),
            }
            w.add_message(js_chan, stamp, json.dumps(msg).encode(), stamp, k)
            for rc, tc, r, extra, pnames, theta, th0 in per_scheme:
                rmsg: dict[str, Any] = {"t_s": float(t[k]), "name": names, "r": _num(r[k])}
                joints: dict[str, dict[str, float | None]] = {
                    n: {"r": rmsg["r"][j]} for j, n in enumerate(names)
                }
                for key, arr in extra.items():
                    if arr is not None:
                        vals = _num(arr[k])
                        rmsg[key] = vals
                        for j, n in enumerate(names):
                            joints[n][key] = vals[j]
                rmsg["joints"] = joints
                w.add_message(rc, stamp, json.dumps(rmsg).encode(), stamp, k)
                if tc is not None and theta is not None:
                    with np.errstate(divide="ignore", invalid="ignore"):
                        ratio = theta[k] / th0
                    tmsg = {"name": pnames, "value": _num(theta[k]), "ratio": _num(ratio)}
                    w.add_message(tc, stamp, json.dumps(tmsg).encode(), stamp, k)
        t0 = int(t_ns[0]) if s.n_samples else 0
        for o, _rc, _tc, ec in chans:
            for seq, e in enumerate(o.detection.events):
                stamp = int(e.start_ns) if e.start_ns else t0 + int(e.start_s * 1e9)
                doc = jsonable(e.to_dict())
                if not doc.get("scheme"):
                    doc["scheme"] = o.scheme
                w.add_message(ec, stamp, json.dumps(doc).encode(), stamp, seq)
        w.finish()  # type: ignore[no-untyped-call]
