"""The report of ``fdi-replay identify`` (profile): each log's fit and each joint's
threshold model against the healthy residual, as one self-contained HTML page with
its PNG figures. Log names are escaped in the HTML and drawn without mathtext.
"""

from __future__ import annotations

import base64
import html
import io
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fdi_replay.atomic import atomic_write_bytes, atomic_write_text
from fdi_replay.identify.profile import LogData, Profile, healthy_residuals

__all__ = ["write_profile_report"]

_DATA = "#000000"
_MODEL = "#0072B2"
_THRESH = "#D55E00"


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def _fit_figure(p: Profile, name: str) -> bytes:
    c = p.curves[name]
    joints = p.model.joint_names
    fig = Figure(figsize=(9, 2.4 * len(joints)), layout="constrained")
    axs = fig.subplots(len(joints), 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axs):
        ax.plot(c["t_s"], c["torque"][:, i], color=_DATA, lw=1.0,
                label="torque received, filtered L_K[u_a]")  # fmt: skip
        ax.plot(c["t_s"], c["model"][:, i], color=_MODEL, lw=1.0, label="identified model")
        ax.set_ylabel(f"{joints[i]} [N·m]", parse_math=False)
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(f"{name}: filtered torque and the model's (R² per joint in the table)",
                 parse_math=False)  # fmt: skip
    return _png(fig)


def _threshold_figure(p: Profile, log: LogData) -> bytes:
    from fdi_replay.detect.thresholds import profile_threshold, threshold_features

    rf, blanked, ua = healthy_residuals(log, p.model, p.actuator, p.settings)
    feats = threshold_features(log.t_s, log.qd, ua, p.settings.window_s, log.segments)
    joints = p.model.joint_names
    fig = Figure(figsize=(9, 2.2 * len(joints)), layout="constrained")
    axs = fig.subplots(len(joints), 1, sharex=True, squeeze=False)[:, 0]
    for i, ax in enumerate(axs):
        h = profile_threshold(p.threshold_model[joints[i]], feats[i])
        r = np.where(blanked, np.nan, np.abs(rf[:, i]))
        ax.plot(log.t_s, r, color=_MODEL, lw=0.9, label="|r̄| healthy residual")
        ax.plot(log.t_s, h, color=_THRESH, lw=1.2, label="fault threshold (model)")
        ax.set_ylabel(f"{joints[i]} [N·m]", parse_math=False)
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle(f"{log.name}: healthy residual against the threshold model", parse_math=False)
    return _png(fig)


def write_profile_report(p: Profile, logs: list[LogData], folder: str | Path) -> Path:
    """Write ``identify.html`` and its figures into ``folder``; return the page."""
    folder = Path(folder)
    folder.mkdir(parents=True, exist_ok=True)
    esc = html.escape
    parts = [
        "<!doctype html><html><head><meta charset='utf-8'>",
        "<meta http-equiv='Content-Security-Policy' content=\"default-src 'none'; "
        "img-src data:; style-src 'unsafe-inline'\">",
        "<title>fdi-replay identify</title>",
        "<style>body{font-family:sans-serif;max-width:1000px;margin:auto}"
        "table{border-collapse:collapse}td,th{border:1px solid #ccc;padding:2px 6px}"
        ".warn{background:#fff3cd;padding:6px}</style></head><body>",
        f"<h1>Robot profile identified from {len(logs)} healthy log(s)</h1>",
    ]
    for w in p.warnings:
        parts.append(f"<p class='warn'>Warning: {esc(w)}</p>")
    parts.append("<h2>Per joint</h2><table><tr><th>joint</th><th>R²</th><th>RMS [N·m]</th>"
                 "<th>delay [ms]</th><th>lag [ms]</th><th>gain</th><th>offset [N·m]</th>"
                 "<th>threshold model</th>"
                 "<th>smallest step fault seen in 0.15 s [N·m]</th></tr>")  # fmt: skip
    a = p.actuator
    for i, j in enumerate(p.model.joint_names):
        tm = ", ".join(f"{k} = {v:.3g}" for k, v in p.threshold_model[j].items())
        parts.append(
            f"<tr><td>{esc(j)}</td><td>{p.r2[j]:.3f}</td><td>{p.rms[j]:.3g}</td>"
            f"<td>{1e3 * a.delay_s[i]:.1f}</td><td>{1e3 * a.lag_s[i]:.1f}</td>"
            f"<td>{a.gain_of(i):.3g}</td><td>{a.offset[i]:+.3g}</td><td>{esc(tm)}</td>"
            f"<td>{p.sensitivity.get(j, float('nan')):.3g}</td></tr>"
        )
    parts.append("</table><h2>Coefficients</h2><table><tr><th>name</th><th>identified</th>"
                 "<th>± standard error</th><th>prior</th></tr>")  # fmt: skip
    for k, n in enumerate(p.names):
        parts.append(f"<tr><td>{esc(n)}</td><td>{p.theta[k]:.5g}</td><td>{p.se[k]:.2g}</td>"
                     f"<td>{p.prior[k]:.5g}</td></tr>")  # fmt: skip
    parts.append(f"</table><p>Observer gain K = {p.settings.K:g} 1/s, velocities "
                 f"{esc(p.settings.velocity)}, detection window {p.settings.window_s:g} s; the "
                 f"fault threshold is {p.settings.margin:g}× the healthy residual's 99.9th "
                 "percentile relative to the model.</p>")  # fmt: skip
    for k, log in enumerate(logs):
        parts.append(f"<h2>{esc(log.name)}</h2>")
        for kind, data in (("fit", _fit_figure(p, log.name)),
                           ("threshold", _threshold_figure(p, log))):  # fmt: skip
            fname = f"log{k + 1}_{kind}.png"
            atomic_write_bytes(folder / fname, data)
            b64 = base64.b64encode(data).decode("ascii")
            parts.append(f"<img alt='{esc(log.name)} {kind}' style='max-width:100%' "
                         f"src='data:image/png;base64,{b64}'>")  # fmt: skip
    parts.append("</body></html>")
    page = folder / "identify.html"
    atomic_write_text(page, "\n".join(parts))
    return page
