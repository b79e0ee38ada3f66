"""Headless Chromium driven over the DevTools protocol, for the browser tests of the report.

Debian's ``chromium`` is started once per test session with a fresh profile and
``--remote-debugging-port=0``; the port is read from the ``DevToolsActivePort`` file Chromium
writes into the profile. One websocket to the browser carries every command; each page is its
own target with a flattened session, so its console messages, exceptions and network requests
are collected per page.
"""

from __future__ import annotations

import base64
import json
import os
import shutil
import subprocess
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

import pytest

CHROMIUM_FLAGS = [
    "--headless",
    "--no-sandbox",
    "--disable-gpu",
    "--disable-quic",
    "--no-first-run",
    "--disable-background-networking",
    "--disable-component-update",
    "--disable-sync",
    "--disable-extensions",
    "--remote-debugging-port=0",
    "--remote-allow-origins=*",
]
START_TIMEOUT_S = 30
COMMAND_TIMEOUT_S = 60


def find_chromium() -> str | None:
    """``$METRO_CHROMIUM`` or Debian's ``chromium`` on PATH."""
    env = os.environ.get("METRO_CHROMIUM")
    if env:
        return env
    return shutil.which("chromium") or shutil.which("chromium-browser")


@dataclass
class PageRun:
    """What one page load did: console messages, exceptions, requests, and the page's session."""

    url: str
    session: str
    console: list[dict] = field(default_factory=list)  # Runtime.consoleAPICalled + Log.entryAdded
    exceptions: list[dict] = field(default_factory=list)
    requests: list[str] = field(default_factory=list)  # every URL the page asked for

    @property
    def console_errors(self) -> list[str]:
        out = []
        for m in self.console:
            if m.get("type") in ("error", "assert") or m.get("level") == "error":
                out.append(json.dumps(m)[:300])
        return out + [json.dumps(e)[:300] for e in self.exceptions]

    @property
    def other_requests(self) -> list[str]:
        """Requests other than the page's own document."""
        return [u for u in self.requests if u != self.url]


class Browser:
    def __init__(self, executable: str):
        import websocket  # websocket-client

        self.profile = Path(tempfile.mkdtemp(prefix="metro-chromium-"))
        self.log = open(self.profile.parent / f"{self.profile.name}.log", "wb")  # noqa: SIM115
        self.proc = subprocess.Popen(
            [executable, *CHROMIUM_FLAGS, f"--user-data-dir={self.profile}", "about:blank"],
            stdout=self.log,
            stderr=self.log,
            stdin=subprocess.DEVNULL,
        )
        port_file = self.profile / "DevToolsActivePort"
        deadline = time.monotonic() + START_TIMEOUT_S
        while not (port_file.exists() and len(port_file.read_text().splitlines()) >= 2):
            if self.proc.poll() is not None or time.monotonic() > deadline:
                self.close()
                raise RuntimeError(f"chromium did not start (see {self.log.name})")
            time.sleep(0.05)
        port, path = port_file.read_text().splitlines()[:2]
        self.ws = websocket.create_connection(
            f"ws://127.0.0.1:{port}{path}", timeout=COMMAND_TIMEOUT_S, suppress_origin=True
        )
        self._id = 0
        self._events: list[dict] = []

    # --- protocol ------------------------------------------------------------------------
    def send(self, method: str, params: dict | None = None, session: str | None = None) -> dict:
        self._id += 1
        msg = {"id": self._id, "method": method, "params": params or {}}
        if session:
            msg["sessionId"] = session
        self.ws.send(json.dumps(msg))
        while True:
            reply = json.loads(self.ws.recv())
            if reply.get("id") == self._id:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self._events.append(reply)

    def wait_for(self, method: str, session: str, timeout_s: float = COMMAND_TIMEOUT_S) -> dict:
        deadline = time.monotonic() + timeout_s
        while True:
            for k, e in enumerate(self._events):
                if e.get("method") == method and e.get("sessionId") == session:
                    return self._events.pop(k)
            if time.monotonic() > deadline:
                raise TimeoutError(f"no {method} within {timeout_s} s")
            self._events.append(json.loads(self.ws.recv()))

    def _drain(self, run: PageRun) -> None:
        keep = []
        for e in self._events:
            if e.get("sessionId") != run.session:
                keep.append(e)
                continue
            m, p = e.get("method"), e.get("params", {})
            if m == "Runtime.consoleAPICalled":
                run.console.append(
                    {"type": p.get("type"), "args": [a.get("value") for a in p.get("args", [])]}
                )
            elif m == "Log.entryAdded":
                run.console.append(
                    {
                        "level": p["entry"].get("level"),
                        "text": p["entry"].get("text"),
                        "url": p["entry"].get("url"),
                    }
                )
            elif m == "Runtime.exceptionThrown":
                run.exceptions.append(p.get("exceptionDetails", {}))
            elif m == "Network.requestWillBeSent":
                run.requests.append(p["request"]["url"])
        self._events = keep

    # --- pages ---------------------------------------------------------------------------
    def open(
        self, path: Path, width: int = 1200, height: int = 1600, settle_s: float = 0.5
    ) -> PageRun:
        """Load a local file in a new tab with logging on; returns what it did."""
        target = self.send("Target.createTarget", {"url": "about:blank"})["targetId"]
        session = self.send("Target.attachToTarget", {"targetId": target, "flatten": True})[
            "sessionId"
        ]
        for domain in ("Page", "Runtime", "Log", "Network"):
            self.send(f"{domain}.enable", session=session)
        self.send(
            "Emulation.setDeviceMetricsOverride",
            {"width": width, "height": height, "deviceScaleFactor": 1, "mobile": False},
            session=session,
        )
        url = Path(path).resolve().as_uri()
        run = PageRun(url=url, session=session)
        self.send("Page.navigate", {"url": url}, session=session)
        self.wait_for("Page.loadEventFired", session)
        # let late work (timers, lazy resources) show up before judging the page
        end = time.monotonic() + settle_s
        self.ws.settimeout(0.1)
        try:
            while time.monotonic() < end:
                try:
                    self._events.append(json.loads(self.ws.recv()))
                except Exception:  # noqa: BLE001 - the websocket's timeout: nothing came
                    pass
        finally:
            self.ws.settimeout(COMMAND_TIMEOUT_S)
        self._drain(run)
        return run

    def screenshot_png(self, run: PageRun) -> bytes:
        data = self.send("Page.captureScreenshot", {"format": "png"}, session=run.session)["data"]
        return base64.b64decode(data)

    def print_pdf(self, run: PageRun) -> bytes:
        # No Chromium header/footer: the page numbers must come from the report's own CSS.
        data = self.send(
            "Page.printToPDF",
            {"printBackground": True, "preferCSSPageSize": True, "displayHeaderFooter": False},
            session=run.session,
        )["data"]
        return base64.b64decode(data)

    def close(self) -> None:
        try:
            if getattr(self, "ws", None) is not None:
                self.ws.close()
        finally:
            if self.proc.poll() is None:
                self.proc.terminate()
                try:
                    self.proc.wait(10)
                except subprocess.TimeoutExpired:
                    self.proc.kill()
                    self.proc.wait(10)
            self.log.close()
            shutil.rmtree(self.profile, ignore_errors=True)


@pytest.fixture(scope="session")
def browser():
    executable = find_chromium()
    if executable is None:
        reason = (
            "Debian chromium is not installed (apt-get install chromium); "
            "set METRO_CHROMIUM to another Chromium binary"
        )
        if os.environ.get("METRO_REQUIRE_CHROMIUM"):
            pytest.fail(f"METRO_REQUIRE_CHROMIUM is set but {reason}")  # CI must not skip these
        pytest.skip(reason)
    pytest.importorskip("websocket", reason="websocket-client is needed to drive chromium")
    b = Browser(executable)
    yield b
    b.close()
