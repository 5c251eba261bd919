"""Headless Chromium for tests (Debian's ``chromium`` package, ``make test`` installs it), driven
through the DevTools protocol over a pipe (``--remote-debugging-pipe``: JSON messages ended by a
NUL byte on file descriptors 3 and 4), so that nothing but the standard library is needed.

``load(path)`` opens a page offline and returns what the tests look at: every console message
and uncaught exception, each image's decoded size, the page's text, a full-page screenshot and
the page printed to PDF.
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

CHROMIUM = "/usr/bin/chromium"


def chromium() -> str:
    """The browser, or an AssertionError that says how to get it (a missing browser fails the
    test: it is never skipped)."""
    found = CHROMIUM if os.access(CHROMIUM, os.X_OK) else shutil.which("chromium")
    assert found, ("no chromium: `make test` installs Debian's package (apt-get install -y chromium); "
                   "or install it yourself")
    return found


@dataclass
class Page:
    console: list[dict] = field(default_factory=list)   # {"level", "text"} of console calls and log entries
    exceptions: list[str] = field(default_factory=list)
    images: list[dict] = field(default_factory=list)    # {"src_kind", "complete", "width", "height", "alt"}
    requests: list[str] = field(default_factory=list)   # every URL the page asked for
    text: str = ""
    numbers: dict = field(default_factory=dict)         # data-key -> (text, data-value)
    screenshot: bytes = b""
    pdf: bytes = b""                                    # the page printed (its print stylesheet)

    @property
    def errors(self) -> list[str]:
        return [m["text"] for m in self.console if m["level"] in ("error", "assert")] + self.exceptions


class _DevTools:
    def __init__(self, binary: str, profile: str):
        to_browser_r, self._to_browser = os.pipe()
        self._from_browser, from_browser_w = os.pipe()

        def plumbing():  # in the child: the browser reads commands on fd 3, writes replies on fd 4
            import fcntl

            # copies above 9 first: either end may itself be fd 3 or 4
            read_end, write_end = (fcntl.fcntl(fd, fcntl.F_DUPFD, 10) for fd in (to_browser_r, from_browser_w))
            os.dup2(read_end, 3)
            os.dup2(write_end, 4)

        self.process = subprocess.Popen(
            [binary, "--headless", "--remote-debugging-pipe", "--no-sandbox", "--disable-gpu",
             "--no-first-run", "--no-default-browser-check", "--disable-extensions", "--disable-background-networking",
             "--disable-component-update", "--disable-sync", "--mute-audio", f"--user-data-dir={profile}",
             "about:blank"],
            preexec_fn=plumbing, pass_fds=(3, 4),
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
        os.close(to_browser_r)
        os.close(from_browser_w)
        self._buffer = b""
        self._next = 0
        self.events: list[dict] = []

    def send(self, method: str, session: str | None = None, timeout: float = 60.0, **params) -> dict:
        self._next += 1
        message = {"id": self._next, "method": method, "params": params}
        if session:
            message["sessionId"] = session
        os.write(self._to_browser, json.dumps(message).encode() + b"\0")
        deadline = time.monotonic() + timeout
        while True:
            reply = self._read(deadline)
            if reply.get("id") == self._next:
                if "error" in reply:
                    raise RuntimeError(f"{method}: {reply['error']}")
                return reply.get("result", {})
            self.events.append(reply)

    def _read(self, deadline: float) -> dict:
        import select

        while b"\0" not in self._buffer:
            left = deadline - time.monotonic()
            ready, _, _ = select.select([self._from_browser], [], [], max(0.0, left))
            if not ready:
                raise TimeoutError("chromium did not answer in time")
            chunk = os.read(self._from_browser, 1 << 20)
            if not chunk:
                raise RuntimeError("chromium closed the DevTools pipe: " + self.process.stderr.read().decode(errors="replace")[-2000:])
            self._buffer += chunk
        message, self._buffer = self._buffer.split(b"\0", 1)
        return json.loads(message)

    def wait_for(self, method: str, session: str, timeout: float = 60.0) -> dict:
        deadline = time.monotonic() + timeout
        for event in self.events:
            if event.get("method") == method and event.get("sessionId") == session:
                return event
        while True:
            event = self._read(deadline)
            self.events.append(event)
            if event.get("method") == method and event.get("sessionId") == session:
                return event

    def close(self) -> None:
        try:
            self.send("Browser.close", timeout=10)
        except (RuntimeError, TimeoutError, OSError):
            pass
        try:
            self.process.wait(timeout=10)
        except subprocess.TimeoutExpired:
            self.process.kill()
            self.process.wait()
        self.process.stderr.close()
        os.close(self._to_browser)
        os.close(self._from_browser)


_READ_PAGE = """(() => ({
  images: Array.from(document.images).map(img => ({
    src_kind: img.currentSrc.split(',')[0].slice(0, 40), complete: img.complete,
    width: img.naturalWidth, height: img.naturalHeight, alt: img.alt})),
  text: document.body.innerText,
  numbers: Object.fromEntries(Array.from(document.querySelectorAll('[data-key]')).map(
    e => [e.dataset.key, [e.textContent, e.dataset.value]])),
  height: Math.ceil(document.documentElement.scrollHeight),
}))()"""


def load(path, width: int = 1200) -> Page:
    """Open ``path`` (a local HTML file) in headless Chromium with the network cut off, wait for
    it to load, and read it back."""
    binary = chromium()
    profile = tempfile.mkdtemp(prefix="report-chromium-")
    tools = _DevTools(binary, profile)
    page = Page()
    try:
        target = tools.send("Target.createTarget", url="about:blank")["targetId"]
        session = tools.send("Target.attachToTarget", targetId=target, flatten=True)["sessionId"]
        for domain in ("Page", "Runtime", "Log", "Network"):
            tools.send(f"{domain}.enable", session)
        tools.send("Network.emulateNetworkConditions", session, offline=True, latency=0,
                   downloadThroughput=-1, uploadThroughput=-1)
        tools.send("Emulation.setDeviceMetricsOverride", session, width=width, height=900, deviceScaleFactor=1,
                   mobile=False)
        tools.send("Page.navigate", session, url=Path(path).resolve().as_uri())
        tools.wait_for("Page.loadEventFired", session)
        found = tools.send("Runtime.evaluate", session, expression=_READ_PAGE, returnByValue=True)["result"]["value"]
        page.images, page.text, page.numbers = found["images"], found["text"], found["numbers"]
        shot = tools.send("Page.captureScreenshot", session, format="png", captureBeyondViewport=True,
                          clip={"x": 0, "y": 0, "width": width, "height": min(found["height"], 16000), "scale": 1})
        page.screenshot = base64.b64decode(shot["data"])
        printed = tools.send("Page.printToPDF", session, printBackground=True, preferCSSPageSize=True)
        page.pdf = base64.b64decode(printed["data"])
        for event in tools.events:
            if event.get("sessionId") != session:
                continue
            method, params = event.get("method"), event.get("params", {})
            if method == "Runtime.consoleAPICalled":
                text = " ".join(str(a.get("value", a.get("description", ""))) for a in params.get("args", []))
                page.console.append({"level": params.get("type", ""), "text": text})
            elif method == "Log.entryAdded":
                entry = params.get("entry", {})
                page.console.append({"level": entry.get("level", ""), "text": entry.get("text", "")})
            elif method == "Runtime.exceptionThrown":
                page.exceptions.append(params.get("exceptionDetails", {}).get("text", "exception"))
            elif method == "Network.requestWillBeSent":
                url = params.get("request", {}).get("url", "")
                page.requests.append(url.split(",", 1)[0] if url.startswith("data:") else url)
    finally:
        tools.close()
        shutil.rmtree(profile, ignore_errors=True)
    return page
