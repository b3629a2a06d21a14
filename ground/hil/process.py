"""Starting and stopping the ``cubecorr-fsw`` process (docs/hil.md "The process").

Where the binary is found, first match wins:

1. ``$CUBECORR_FSW`` (a path);
2. ``flight/bin/cubecorr-fsw`` next to the installed ``flight._core`` module (scikit-build-core
   installs it there, editable installs included);
3. ``build/dev/cubecorr-fsw`` in the source tree (the editable build directory of
   ``make build`` and of CI).

:class:`FswProcess` is a context manager: however the ``with`` block ends (normally, by an
exception or by Ctrl-C), the process is stopped -- SIGTERM, then SIGKILL after a grace period --
and reaped, so no orphan is left. The FSW is also started with ``--die-with-parent`` (it gets
SIGTERM if this Python process dies) and an idle timeout.
"""

from __future__ import annotations

import os
import selectors
import signal
import subprocess
from dataclasses import dataclass, field
from pathlib import Path

from flight.errors import InputError

ENV_BINARY = "CUBECORR_FSW"
_REPO = Path(__file__).resolve().parents[2]


def find_fsw_binary() -> Path:
    """The cubecorr-fsw executable (module docstring); InputError when none is found."""
    env = os.environ.get(ENV_BINARY)
    candidates: list[Path] = [Path(env)] if env else []
    try:
        from flight import _core

        candidates.append(Path(_core.__file__).resolve().parent / "bin" / "cubecorr-fsw")
    except ImportError:
        pass
    candidates.append(_REPO / "build" / "dev" / "cubecorr-fsw")
    for c in candidates:
        if c.is_file() and os.access(c, os.X_OK):
            return c
    raise InputError("cubecorr-fsw not found: build it (make build) or set $CUBECORR_FSW; "
                     f"looked in {', '.join(str(c) for c in candidates)}")


@dataclass
class FswProcess:
    """``with FswProcess() as fsw:`` starts cubecorr-fsw on loopback; ``fsw.address`` is its
    UDP address."""

    binary: Path | None = None
    bind: str = "127.0.0.1:0"
    allow_non_loopback: bool = False
    idle_timeout_s: float = 120.0
    start_timeout_s: float = 10.0
    stop_timeout_s: float = 5.0
    address: tuple[str, int] = ("", 0)
    stderr_text: str = ""
    returncode: int | None = None
    _proc: subprocess.Popen | None = field(default=None, repr=False)

    def start(self) -> FswProcess:
        exe = Path(self.binary) if self.binary is not None else find_fsw_binary()
        if not (exe.is_file() and os.access(exe, os.X_OK)):
            raise InputError(f"cubecorr-fsw binary {exe} is not an executable file")
        cmd = [str(exe), "--bind", self.bind, "--die-with-parent",
               "--idle-timeout", str(self.idle_timeout_s)]
        if self.allow_non_loopback:
            cmd.append("--allow-non-loopback")
        self._proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                                      text=True)
        try:
            self.address = self._read_address()
        except BaseException:
            self.stop()
            raise
        return self

    def _read_address(self) -> tuple[str, int]:
        assert self._proc is not None and self._proc.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(self._proc.stdout, selectors.EVENT_READ)
        ready = sel.select(self.start_timeout_s)
        sel.close()
        line = self._proc.stdout.readline() if ready else ""
        prefix = "cubecorr-fsw listening on "
        if not line.startswith(prefix):
            raise RuntimeError(f"cubecorr-fsw did not start (first line {line!r})")
        host, _, port = line[len(prefix):].strip().rpartition(":")
        return host, int(port)

    @property
    def pid(self) -> int | None:
        return self._proc.pid if self._proc is not None else None

    def running(self) -> bool:
        return self._proc is not None and self._proc.poll() is None

    def wait(self, timeout_s: float) -> int:
        """Wait for a requested exit (shutdown telecommand); returns the exit status."""
        assert self._proc is not None
        self.returncode = self._proc.wait(timeout=timeout_s)
        self._collect()
        return self.returncode

    def stop(self) -> None:
        """SIGTERM, then SIGKILL after stop_timeout_s; always reaps the process."""
        p = self._proc
        if p is None:
            return
        if p.poll() is None:
            p.send_signal(signal.SIGTERM)
            try:
                p.wait(timeout=self.stop_timeout_s)
            except subprocess.TimeoutExpired:
                p.kill()
                p.wait()
        self.returncode = p.returncode
        self._collect()

    def _collect(self) -> None:
        p = self._proc
        if p is None:
            return
        if p.stderr is not None and not p.stderr.closed:
            self.stderr_text = p.stderr.read()
            p.stderr.close()
        if p.stdout is not None and not p.stdout.closed:
            p.stdout.close()

    def __enter__(self) -> FswProcess:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
