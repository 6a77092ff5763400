"""A headless Chromium driven through the DevTools protocol, for testing the HTML pages.

The system's Chromium (Debian's ``chromium`` package, installed by ``make install``) is
started with a fresh profile, its DevTools port picked by the browser itself
(``--remote-debugging-port=0``, read back from ``DevToolsActivePort``), and spoken to over
one websocket (``websocket-client``) with flattened target sessions. Nothing is
downloaded: no browser build of its own, no driver.

A :class:`Page` records every console message, uncaught exception, log entry and network
request of what it loads, so a test can fail on any console error or any request that
leaves the machine's files (``http:``, ``https:``, ``ws:``, ...).
"""

from __future__ import annotations

import base64
import io
import json
import os
import shutil
import subprocess
import tempfile
import time
from pathlib import Path

#: Flags under which Chromium renders WebGL (Meshcat) headless on these machines; with
#: --disable-gpu it hung.
CHROMIUM_FLAGS = (
    "--headless=new",
    "--use-angle=swiftshader",
    "--enable-unsafe-swiftshader",
    "--no-sandbox",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-default-apps",
    "--disable-extensions",
    "--no-first-run",
    "--no-default-browser-check",
    "--mute-audio",
    "--hide-scrollbars",
)

#: URL schemes that stay on this machine.
LOCAL_SCHEMES = ("file:", "data:", "blob:", "about:", "chrome:", "devtools:", "chrome-error:")


def find_chromium() -> str | None:
    """Path of the Chromium executable (``HANDOVER_CHROMIUM`` overrides), or None."""
    env = os.environ.get("HANDOVER_CHROMIUM")
    if env:
        return env if Path(env).exists() else None
    for name in ("chromium", "chromium-browser", "google-chrome", "chrome"):
        path = shutil.which(name)
        if path:
            return path
    return None


class BrowserError(RuntimeError):
    """The browser could not be started or did not answer."""


class Browser:
    """One headless Chromium process with its own throw-away profile."""

    def __init__(self, executable: str, *, timeout: float = 60.0):
        import websocket

        self._profile = tempfile.mkdtemp(prefix="handover-chromium-")
        self._log = open(Path(self._profile) / "stderr.log", "wb")
        self.process = subprocess.Popen(
            [executable, *CHROMIUM_FLAGS, f"--user-data-dir={self._profile}",
             "--remote-debugging-port=0", "--remote-allow-origins=*", "about:blank"],
            stdout=subprocess.DEVNULL, stderr=self._log, stdin=subprocess.DEVNULL,
        )
        port_file = Path(self._profile) / "DevToolsActivePort"
        deadline = time.monotonic() + timeout
        while not (port_file.exists() and len(port_file.read_text().splitlines()) >= 2):
            if self.process.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise BrowserError(f"Chromium did not start: {self.stderr()[-2000:]}")
            time.sleep(0.1)
        port, path = port_file.read_text().splitlines()[:2]
        self._ws = websocket.create_connection(f"ws://127.0.0.1:{port}{path}",
                                               timeout=timeout, suppress_origin=True)
        self._next_id = 0
        self._events: list[dict] = []

    def stderr(self) -> str:
        try:
            return (Path(self._profile) / "stderr.log").read_text(errors="replace")
        except OSError:
            return ""

    # --- the protocol -------------------------------------------------------------------

    def send(self, method: str, params: dict | None = None, *, session: str | None = None,
             timeout: float = 60.0) -> dict:
        """Call ``method`` and return its result (events that arrive meanwhile are kept)."""
        self._next_id += 1
        msg = {"id": self._next_id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        self._ws.send(json.dumps(msg))
        deadline = time.monotonic() + timeout
        while True:
            reply = self._receive(deadline)
            if reply.get("id") == self._next_id:
                if "error" in reply:
                    raise BrowserError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self._events.append(reply)

    def _receive(self, deadline: float) -> dict:
        import websocket

        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise BrowserError("Chromium did not answer in time")
        self._ws.settimeout(remaining)
        try:
            return json.loads(self._ws.recv())
        except websocket.WebSocketTimeoutException:
            raise BrowserError("Chromium did not answer in time") from None

    def pump(self, seconds: float) -> None:
        """Collect events for ``seconds``."""
        import websocket

        deadline = time.monotonic() + seconds
        while (remaining := deadline - time.monotonic()) > 0:
            self._ws.settimeout(remaining)
            try:
                self._events.append(json.loads(self._ws.recv()))
            except websocket.WebSocketTimeoutException:
                return

    def take_events(self, session: str) -> list[dict]:
        mine = [e for e in self._events if e.get("sessionId") == session]
        self._events = [e for e in self._events if e.get("sessionId") != session]
        return mine

    def new_page(self, width: int = 1200, height: int = 900) -> Page:
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget",
                            {"targetId": target, "flatten": True})["sessionId"]
        return Page(self, session, width, height)

    def close(self) -> None:
        try:
            if getattr(self, "_ws", None) is not None:
                self._ws.close()
        finally:
            if self.process.poll() is None:
                self.process.terminate()
                try:
                    self.process.wait(10)
                except subprocess.TimeoutExpired:
                    self.process.kill()
                    self.process.wait(10)
            self._log.close()
            shutil.rmtree(self._profile, ignore_errors=True)

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


class Page:
    """One tab: loads a file, records what happened, evaluates scripts, takes screenshots."""

    def __init__(self, browser: Browser, session: str, width: int, height: int):
        self.browser, self.session = browser, session
        self.console: list[tuple[str, str]] = []  # (level, text)
        self.exceptions: list[str] = []
        self.requests: list[str] = []
        self.failed_requests: list[str] = []
        for domain in ("Page", "Runtime", "Log", "Network"):
            self._send(f"{domain}.enable")
        self._send("Emulation.setDeviceMetricsOverride",
                   {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False})
        self._loaded = False

    def _send(self, method, params=None, timeout: float = 60.0):
        return self.browser.send(method, params, session=self.session, timeout=timeout)

    def _digest(self) -> None:
        for e in self.browser.take_events(self.session):
            method, p = e.get("method", ""), e.get("params", {})
            if method == "Runtime.consoleAPICalled":
                text = " ".join(str(a.get("value", a.get("description", "")))
                                for a in p.get("args", []))
                self.console.append((p.get("type", ""), text))
            elif method == "Runtime.exceptionThrown":
                d = p.get("exceptionDetails", {})
                self.exceptions.append(
                    d.get("exception", {}).get("description") or d.get("text", ""))
            elif method == "Log.entryAdded":
                entry = p.get("entry", {})
                self.console.append((entry.get("level", ""),
                                     f"{entry.get('text', '')} {entry.get('url', '')}".strip()))
            elif method == "Network.requestWillBeSent":
                self.requests.append(p.get("request", {}).get("url", ""))
            elif method == "Network.webSocketCreated":
                self.requests.append(p.get("url", ""))
            elif method == "Network.loadingFailed":
                self.failed_requests.append(p.get("errorText", ""))
            elif method == "Page.loadEventFired":
                self._loaded = True

    def open(self, path: Path, *, timeout: float = 60.0, settle: float = 2.0) -> None:
        """Load ``path`` (a local file) and wait for its load event plus ``settle`` s."""
        self._loaded = False
        self._send("Page.navigate", {"url": Path(path).resolve().as_uri()})
        deadline = time.monotonic() + timeout
        while not self._loaded:
            if time.monotonic() > deadline:
                raise BrowserError(f"{path} did not finish loading in {timeout} s")
            self.browser.pump(0.2)
            self._digest()
        self.wait(settle)

    def wait(self, seconds: float) -> None:
        self.browser.pump(seconds)
        self._digest()

    def evaluate(self, expression: str):
        """The value of a JavaScript expression (awaited if it is a promise)."""
        r = self._send("Runtime.evaluate", {"expression": expression, "returnByValue": True,
                                            "awaitPromise": True})
        self._digest()
        if "exceptionDetails" in r:
            raise BrowserError(f"{expression!r} threw: {r['exceptionDetails']}")
        return r.get("result", {}).get("value")

    def screenshot(self, clip: dict | None = None, full_page: bool = False):
        """The page (or ``clip`` = {x, y, width, height} in page pixels) as an RGB array."""
        import numpy as np
        from PIL import Image

        self._send("Page.bringToFront")  # a tab behind another one is not painted
        params: dict = {"format": "png", "captureBeyondViewport": full_page or bool(clip)}
        if clip:
            params["clip"] = {**clip, "scale": 1}
        data = base64.b64decode(self._send("Page.captureScreenshot", params)["data"])
        self._digest()
        return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))

    # --- what a test asserts on ---------------------------------------------------------

    def errors(self) -> list[str]:
        """Console errors, uncaught exceptions and failed loads seen so far."""
        self._digest()
        out = [f"console {lvl}: {txt}" for lvl, txt in self.console if lvl in ("error", "assert")]
        out += [f"exception: {x}" for x in self.exceptions]
        out += [f"failed request: {x}" for x in self.failed_requests]
        return out

    def network_requests(self) -> list[str]:
        """Every requested URL that is not a local file, data or blob."""
        self._digest()
        return [u for u in self.requests if not u.startswith(LOCAL_SCHEMES)]


def save_png(image, path) -> None:
    """Write an RGB array as a PNG (to look at what the browser rendered)."""
    from PIL import Image

    Image.fromarray(image).save(path)
