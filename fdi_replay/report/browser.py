"""Open a report in headless Chromium through the DevTools protocol (tests, screenshots).

The system's Chromium (``/usr/bin/chromium`` from the distribution's packages) is
started with ``--remote-debugging-port=0`` and a fresh profile; the page is driven
over its DevTools websocket (``websocket-client``, a dev dependency): console
messages, exceptions and CSP violations are collected, input events (wheel, drag,
hover) are dispatched as a user's would be, and screenshots are taken at a given
viewport width. Nothing is downloaded.

``python -m fdi_replay.report.browser PAGE.html OUT.png [--width 1280 --height 900]``
writes a screenshot of the top of a page.
"""

from __future__ import annotations

import base64
import contextlib
import json
import os
import shutil
import signal
import subprocess
import tempfile
import time
import urllib.request
from pathlib import Path
from typing import Any

__all__ = ["FLAGS", "Browser", "find_chromium", "screenshot"]

#: flags that work in a container as root, offline
FLAGS = (
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-dev-shm-usage",
    "--hide-scrollbars",
)

#: recorded in the page before any of its own scripts run
_PROBE = """
window.__fdiViolations = [];
document.addEventListener('securitypolicyviolation', function (e) {
  window.__fdiViolations.push(
    e.violatedDirective + ' ' + (e.blockedURI || '') + ' ' + (e.sample || ''));
});
"""


def find_chromium() -> str | None:
    """The Chromium executable on PATH, if any."""
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        found = shutil.which(name)
        if found:
            return found
    return None


class Browser:
    """One headless Chromium with one page; a context manager."""

    def __init__(self, executable: str | None = None, *, timeout_s: float = 60.0) -> None:
        exe = executable or find_chromium()
        if exe is None:
            raise RuntimeError("no Chromium found (apt-get install chromium)")
        self.exe = exe
        self.timeout_s = timeout_s
        self._dir = tempfile.TemporaryDirectory(prefix="fdi-chromium-")
        self._proc: subprocess.Popen[bytes] | None = None
        self._ws: Any = None
        self._id = 0
        self.events: list[dict[str, Any]] = []

    # -- life cycle -------------------------------------------------------------------
    def __enter__(self) -> Browser:
        profile = Path(self._dir.name) / "profile"
        profile.mkdir()
        self._proc = subprocess.Popen(
            [
                self.exe,
                *FLAGS,
                f"--user-data-dir={profile}",
                "--remote-debugging-address=127.0.0.1",
                "--remote-debugging-port=0",
                "about:blank",
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.DEVNULL,
            start_new_session=True,  # its helpers (zygote, renderers) end with it
        )
        port_file = profile / "DevToolsActivePort"
        deadline = time.monotonic() + self.timeout_s
        while not port_file.is_file() or not port_file.read_text().strip():
            if self._proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"{self.exe} did not start its DevTools endpoint")
            time.sleep(0.05)
        port = int(port_file.read_text().split()[0])
        with urllib.request.urlopen(f"http://127.0.0.1:{port}/json/list", timeout=10) as resp:
            targets = json.loads(resp.read())
        page = next(t for t in targets if t.get("type") == "page")
        import websocket  # websocket-client (dev dependency)

        self._ws = websocket.create_connection(
            page["webSocketDebuggerUrl"], timeout=self.timeout_s, suppress_origin=True
        )
        for domain in ("Page", "Runtime", "Log"):
            self.send(f"{domain}.enable")
        self.send("Page.addScriptToEvaluateOnNewDocument", source=_PROBE)
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def close(self) -> None:
        """Close the connection, end the browser, remove its profile."""
        if self._ws is not None:
            with contextlib.suppress(OSError):
                self._ws.close()
            self._ws = None
        if self._proc is not None:
            self._signal_group(signal.SIGTERM)
            try:
                self._proc.wait(timeout=10)
            except subprocess.TimeoutExpired:
                self._signal_group(signal.SIGKILL)
                self._proc.wait(timeout=10)
            # helpers still writing into the profile must be gone before it is removed
            self._signal_group(signal.SIGKILL)
            self._proc = None
        for _ in range(20):
            try:
                self._dir.cleanup()
                break
            except OSError:  # a helper's last file landed while removing: try again
                time.sleep(0.1)

    def _signal_group(self, sig: signal.Signals) -> None:
        if self._proc is None:
            return
        with contextlib.suppress(ProcessLookupError, PermissionError):
            os.killpg(self._proc.pid, sig)

    # -- protocol ---------------------------------------------------------------------
    def send(self, method: str, **params: Any) -> dict[str, Any]:
        """Call a DevTools method; return its result (events on the way are kept)."""
        self._id += 1
        my_id = self._id
        self._ws.send(json.dumps({"id": my_id, "method": method, "params": params}))
        while True:
            msg = json.loads(self._ws.recv())
            if msg.get("id") == my_id:
                if "error" in msg:
                    raise RuntimeError(f"{method}: {msg['error']}")
                result: dict[str, Any] = msg.get("result", {})
                return result
            if "method" in msg:
                self.events.append(msg)

    def wait_for(self, method: str, timeout_s: float | None = None) -> dict[str, Any]:
        """Wait for an event ``method`` (or return one already received)."""
        for ev in self.events:
            if ev["method"] == method:
                self.events.remove(ev)
                return ev
        deadline = time.monotonic() + (timeout_s or self.timeout_s)
        while time.monotonic() < deadline:
            msg: dict[str, Any] = json.loads(self._ws.recv())
            if msg.get("method") == method:
                return msg
            if "method" in msg:
                self.events.append(msg)
        raise TimeoutError(f"no {method} within {timeout_s or self.timeout_s} s")

    def evaluate(self, expression: str) -> Any:
        """The value of a JavaScript expression in the page (promises awaited)."""
        res = self.send(
            "Runtime.evaluate", expression=expression, returnByValue=True, awaitPromise=True
        )
        if "exceptionDetails" in res:
            raise RuntimeError(f"{expression[:60]}: {res['exceptionDetails']}")
        return res.get("result", {}).get("value")

    # -- a user's actions -------------------------------------------------------------
    def open(self, path: Path, *, width: int = 1280, height: int = 900) -> None:
        """Load ``path`` at a ``width`` × ``height`` viewport and wait until it settled."""
        self.send(
            "Emulation.setDeviceMetricsOverride",
            width=width,
            height=height,
            deviceScaleFactor=1,
            mobile=False,
        )
        self.events.clear()
        self.send("Page.navigate", url=path.resolve().as_uri())
        self.wait_for("Page.loadEventFired")
        self.evaluate("new Promise(r => requestAnimationFrame(() => requestAnimationFrame(r)))")

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and CSP violations seen so far."""
        self.send("Runtime.evaluate", expression="0")  # flush pending events
        out = []
        for ev in self.events:
            m, p = ev["method"], ev.get("params", {})
            if m == "Runtime.exceptionThrown":
                out.append("exception: " + json.dumps(p.get("exceptionDetails", {}))[:500])
            elif m == "Runtime.consoleAPICalled" and p.get("type") in ("error", "assert"):
                out.append("console: " + json.dumps(p.get("args", []))[:500])
            elif m == "Log.entryAdded" and p.get("entry", {}).get("level") == "error":
                out.append("log: " + str(p["entry"].get("text", ""))[:500])
        out.extend(f"csp: {v}" for v in self.evaluate("window.__fdiViolations || []") or [])
        return out

    def mouse(self, kind: str, x: float, y: float, **extra: Any) -> None:
        """Dispatch one mouse event (``mouseMoved``, ``mousePressed``, ``mouseWheel`` …)."""
        self.send("Input.dispatchMouseEvent", type=kind, x=x, y=y, **extra)

    def screenshot(self, out: Path) -> None:
        """PNG of the viewport as it is now."""
        data = self.send("Page.captureScreenshot", format="png")["data"]
        out.write_bytes(base64.b64decode(data))


def screenshot(page: Path, out: Path, *, width: int = 1280, height: int = 900) -> None:
    """Screenshot of the top of ``page`` at ``width`` × ``height`` pixels."""
    with Browser() as b:
        b.open(page, width=width, height=height)
        b.screenshot(out)
