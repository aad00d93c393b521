"""The ``rerun`` CLI as a child process for the ground station's telemetry view
(groundstation/rerun_view.py): the native viewer (spawn) or the web-viewer server (web), both
bound to 127.0.0.1, with analytics off in the child's environment only (``viewer_env``).
"""

from __future__ import annotations

import importlib.util
import os
import re
import shutil
import socket
import subprocess
import sys
import tempfile
import time
from collections.abc import Mapping
from pathlib import Path
from typing import IO

from groundstation.rerun_blueprint import ViewError, viewer_env, web_viewer_url

SPAWN_GRACE_S = 0.5
_ANSI = re.compile(r"\x1b\[[0-9;]*m")


def rerun_executable() -> Path:
    """Path of the ``rerun`` CLI binary shipped in the rerun-sdk wheel."""
    spec = importlib.util.find_spec("rerun_cli")
    if spec is None or spec.origin is None:
        raise ViewError("rerun CLI not installed (package rerun_cli); run `uv sync` or use --save")
    exe = Path(spec.origin).parent / ("rerun.exe" if sys.platform.startswith("win") else "rerun")
    if not exe.exists():
        raise ViewError(f"rerun viewer binary missing at {exe}; reinstall rerun-sdk or use --save")
    return exe


def free_port() -> int:
    """A TCP port free on 127.0.0.1 right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _die_with_us(args: list[str]) -> list[str]:
    """``args`` behind util-linux ``setpriv --pdeathsig TERM`` where there is one: the kernel
    then stops the web server when this process dies, even by SIGKILL (the thread that starts
    it must live as long as the view: the main thread in ``spherebench gcs``). Without setpriv
    (not Linux) the server is stopped by ``close`` only."""
    setpriv = shutil.which("setpriv")
    return [setpriv, "--pdeathsig", "TERM", "--", *args] if setpriv else args


class ViewerProcess:
    """The ``rerun`` CLI as a child: the native viewer (spawn) or the web-viewer server (web).

    Both host the gRPC proxy our stream connects to, bound to 127.0.0.1. The native viewer is
    detached and outlives us (the operator closes its window); the web server is stopped on
    ``close``, or by the kernel when this process dies (``_die_with_us``), since it would
    otherwise keep two ports open.
    """

    def __init__(
        self,
        kind: str,
        grpc_port: int | None = None,
        web_port: int | None = None,
        extra_env: Mapping[str, str] | None = None,
        ready_timeout_s: float = 30.0,
        spawn_grace_s: float = SPAWN_GRACE_S,
    ) -> None:
        """Start the child and wait until its gRPC port accepts connections (ports: TCP)."""
        if kind not in ("spawn", "web"):
            raise ViewError(f"viewer kind must be spawn or web, got {kind!r}")
        self.kind = kind
        self.spawn_grace_s = spawn_grace_s
        self.grpc_port = grpc_port or free_port()
        self.web_port = (web_port or free_port()) if kind == "web" else None
        args = [str(rerun_executable()), "--bind", "127.0.0.1", "--port", str(self.grpc_port)]
        if kind == "web":
            args += ["--serve-web", "--web-viewer-port", str(self.web_port)]
        else:
            args += ["--expect-data-soon", "--hide-welcome-screen"]
        env = viewer_env(os.environ)
        env.update(extra_env or {})
        # the readiness check reads the gRPC server's INFO line
        env["RUST_LOG"] = ",".join(filter(None, [env.get("RUST_LOG"), "re_grpc_server=info",
                                                 "re_sdk::web_viewer=info"]))  # fmt: skip
        self.log: IO[bytes] = tempfile.NamedTemporaryFile(
            prefix=f"spherebench-rerun-{kind}-", suffix=".log", delete=False
        )
        self.proc = subprocess.Popen(
            _die_with_us(args) if kind == "web" else args,
            env=env,
            stdin=subprocess.DEVNULL,
            stdout=self.log,
            stderr=subprocess.STDOUT,
            start_new_session=kind == "spawn",
        )
        self._wait_ready(ready_timeout_s)

    @property
    def grpc_url(self) -> str:
        """The gRPC proxy URL our recording stream connects to."""
        return f"rerun+http://127.0.0.1:{self.grpc_port}/proxy"

    @property
    def url(self) -> str | None:
        """The web viewer's URL (web kind), else None."""
        return web_viewer_url(self.web_port, self.grpc_port) if self.web_port else None

    def log_text(self) -> str:
        """What the child wrote to stdout/stderr so far."""
        return Path(self.log.name).read_text(errors="replace")

    def _ready_markers(self) -> list[str]:
        marks = [f"Listening for gRPC connections on 127.0.0.1:{self.grpc_port}"]
        if self.web_port:
            marks.append(f"Hosting a web-viewer at http://127.0.0.1:{self.web_port}")
        return marks

    def _wait_ready(self, timeout_s: float) -> None:
        # Ready = the child says it listens on our ports (a port that merely accepts could be
        # someone else's) and the port answers.
        deadline = time.monotonic() + timeout_s
        grace_until: float | None = None
        while True:
            now = time.monotonic()
            code = self.proc.poll()
            if code is not None:
                lines = [_ANSI.sub("", ln).strip() for ln in self.log_text().splitlines()]
                lines = [ln for ln in lines if ln]
                errors = [ln for ln in lines if ln.startswith("Error")]
                why = (errors or lines or ["no output"])[-1][:200]
                self.close(force=True)
                raise ViewError(
                    f"rerun viewer exited with code {code} ({why}); "
                    "free the port, or use --save FILE.rrd without a viewer"
                )
            text = _ANSI.sub("", self.log_text())
            if all(m in text for m in self._ready_markers()):
                try:
                    with socket.create_connection(("127.0.0.1", self.grpc_port), timeout=0.2):
                        pass
                except OSError:
                    pass
                else:
                    if self.kind == "web" or (grace_until is not None and now > grace_until):
                        return
                    # the native viewer listens before it opens its window: give a failing
                    # window (no usable display) the time to show
                    grace_until = grace_until or now + self.spawn_grace_s
            if now > deadline:
                self.close(force=True)
                raise ViewError(
                    f"rerun viewer did not listen on 127.0.0.1:{self.grpc_port} within "
                    f"{timeout_s:.0f} s; see {self.log.name} or use --save FILE.rrd"
                )
            time.sleep(0.05)

    def close(self, force: bool = False) -> None:
        """Stop the web server (or, with ``force``, the native viewer too) and drop its log."""
        if self.proc.poll() is None and (self.kind == "web" or force):
            self.proc.terminate()
            try:
                self.proc.wait(timeout=5.0)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
        self.log.close()
        if self.kind == "web" or force:
            Path(self.log.name).unlink(missing_ok=True)
