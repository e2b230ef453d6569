"""The identification report: one self-contained HTML page and its PNG figures.

Figures: measured vs. predicted window-mean torque per joint (identified and
prior model), the fit error over time, and the coefficients relative to the prior
with ±1 standard-error bars. Every string that may come from the log is escaped
in the HTML and drawn without mathtext in the figures.
"""

from __future__ import annotations

import base64
import html
import io
import math
from pathlib import Path

import numpy as np
from matplotlib.figure import Figure

from fdi_replay.atomic import atomic_write_bytes, atomic_write_text
from fdi_replay.identify.core import Identification

__all__ = ["figures", "render_html", "write_report"]


def _png(fig: Figure) -> bytes:
    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    return buf.getvalue()


def figures(result: Identification) -> dict[str, bytes]:
    """PNG bytes by file name: ``torque.png``, ``error.png``, ``parameters.png``."""
    n = len(result.joint_names)
    t = result.t_mid
    out: dict[str, bytes] = {}

    fig = Figure(figsize=(9, 2.6 * n), layout="constrained")
    axs = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axs):
        ax.plot(t, result.measured[:, j], color="k", lw=1.2, label="measured (window mean of u)")
        ax.plot(t, result.predicted[:, j], color="C0", lw=1.0, label="identified model")
        ax.plot(t, result.predicted_prior[:, j], color="C1", lw=0.8, ls="--", label="prior model")
        ax.set_ylabel(f"{result.joint_names[j]} [N·m]", parse_math=False)
        ax.grid(alpha=0.3)
    axs[0].legend(loc="upper right", fontsize=8)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle("Measured vs. predicted torque (window means)")
    out["torque.png"] = _png(fig)

    fig = Figure(figsize=(9, 2.2 * n), layout="constrained")
    axs = fig.subplots(n, 1, sharex=True, squeeze=False)[:, 0]
    for j, ax in enumerate(axs):
        ax.plot(t, result.predicted[:, j] - result.measured[:, j], color="C0", lw=1.0,
                label=f"identified (RMS {result.rms[j]:.3g} N·m)")  # fmt: skip
        ax.plot(t, result.predicted_prior[:, j] - result.measured[:, j], color="C1", lw=0.8,
                ls="--", label=f"prior (RMS {result.rms_prior[j]:.3g} N·m)")  # fmt: skip
        ax.axhline(0.0, color="k", lw=0.5)
        ax.set_ylabel(f"{result.joint_names[j]} error [N·m]", parse_math=False)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(alpha=0.3)
    axs[-1].set_xlabel("t [s]")
    fig.suptitle("Fit error over time (predicted − measured)")
    out["error.png"] = _png(fig)

    fig = Figure(figsize=(9, 3.4), layout="constrained")
    ax = fig.subplots()
    x = np.arange(len(result.names))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = np.where(result.prior != 0, result.theta / result.prior, np.nan)
        err = np.where(result.prior != 0, result.se / np.abs(result.prior), np.nan)
    ok = result.identified.astype(bool)
    ax.axhline(1.0, color="C1", ls="--", lw=1.0, label="prior")
    ax.errorbar(x[ok], ratio[ok], yerr=err[ok], fmt="o", color="C0", capsize=4,
                label="identified ± 1 s.e.")  # fmt: skip
    ax.plot(x[~ok], ratio[~ok], "x", color="0.5", label="not identified (prior kept)")
    ax.set_xticks(x, list(result.names), parse_math=False)
    ax.set_ylabel("value / prior")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    fig.suptitle("Coefficients relative to the prior")
    out["parameters.png"] = _png(fig)
    return out


def _fmt(v: float) -> str:
    return "—" if not math.isfinite(v) else f"{v:.5g}"


def render_html(result: Identification, pngs: dict[str, bytes]) -> str:
    """The report page with the figures inlined as base64 PNG."""
    e = html.escape
    rows = []
    rel = result.rel_se()
    for k, name in enumerate(result.names):
        rows.append(
            "<tr>"
            f"<td>{e(name)}</td><td>{_fmt(float(result.prior[k]))}</td>"
            f"<td>{_fmt(float(result.theta[k]))}</td><td>{_fmt(float(result.se[k]))}</td>"
            f"<td>{'—' if not math.isfinite(rel[k]) else f'{100 * rel[k]:.2f} %'}</td>"
            f"<td>{e(result.status[name])}</td></tr>"
        )
    fit = "".join(
        f"<tr><td>{e(j)}</td><td>{result.rms[i]:.4g}</td><td>{result.rms_prior[i]:.4g}</td>"
        f"<td>{float(np.sqrt(np.mean(result.measured[:, i] ** 2))):.4g}</td></tr>"
        for i, j in enumerate(result.joint_names)
    )
    s = result.settings
    settings = {
        "window [s]": s.window_s, "velocity": s.velocity, "velocity fit half-width [s]": s.smooth_s,
        "max. relative standard error": s.max_rel_se, "physical bounds": s.bounds,
        "windows used": result.n_windows, "condition number (scaled regressor)": result.condition,
    }  # fmt: skip
    prov = "".join(
        f"<tr><th>{e(str(k))}</th><td>{e(str(v))}</td></tr>"
        for k, v in list(settings.items()) + list(result.provenance.items())
    )
    imgs = "".join(
        f'<figure><img alt="{e(name)}" src="data:image/png;base64,'
        f'{base64.b64encode(data).decode("ascii")}"></figure>'
        for name, data in pngs.items()
    )
    title = e(f"Identification — {result.provenance.get('log', 'log')}")
    return f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>{title}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 2em; max-width: 1000px; color: #222; }}
table {{ border-collapse: collapse; margin: 1em 0; }}
td, th {{ border: 1px solid #ccc; padding: 0.25em 0.6em; text-align: left; }}
img {{ max-width: 100%; }}
</style></head><body>
<h1>{title}</h1>
<p>Least squares on the momentum form: over each window
p(t<sub>b</sub>) − p(t<sub>a</sub>) = ∫(u − α) dt, linear in the coefficients, no accelerations.
Coefficients the log does not excite keep their prior values.</p>
<h2>Fit quality</h2>
<table><tr><th>joint</th><th>RMS error, identified [N·m]</th><th>RMS error, prior [N·m]</th>
<th>RMS of measured torque [N·m]</th></tr>{fit}</table>
<h2>Coefficients</h2>
<table><tr><th>name</th><th>prior</th><th>identified</th><th>standard error</th>
<th>relative s.e.</th><th>status</th></tr>{"".join(rows)}</table>
<h2>Figures</h2>{imgs}
<h2>Settings and provenance</h2><table>{prov}</table>
</body></html>
"""


def write_report(result: Identification, folder: str | Path) -> Path:
    """Write ``identification.html`` and the PNGs into ``folder``; return the HTML path."""
    folder = Path(folder)
    pngs = figures(result)
    for name, data in pngs.items():
        atomic_write_bytes(folder / name, data)
    target = folder / "identification.html"
    atomic_write_text(target, render_html(result, pngs))
    return target
