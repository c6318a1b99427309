"""MAVProxy (the ground station from PyPI) as a subprocess driven through its command line (stdin)."""

from __future__ import annotations

import logging
import os
import subprocess
import sys
import threading
import time
from pathlib import Path

logger = logging.getLogger(__name__)

MAVPROXY_MODULES = "wp,param,arm,mode,misc,cmdlong"  # no map / console / terrain / ftp


def mavproxy_argv(port: int, state_dir: Path) -> list[str]:
    """The command line: listen on 127.0.0.1:port for the vehicle, state and logs under state_dir."""
    exe = Path(sys.executable).with_name("mavproxy.py")
    head = [str(exe)] if exe.exists() else [sys.executable, "-m", "MAVProxy.mavproxy"]
    return head + [f"--master=udpin:127.0.0.1:{port}", f"--state-basedir={state_dir}", "--aircraft=twin",
                   f"--default-modules={MAVPROXY_MODULES}"]


class MavproxyProcess:
    """mavproxy.py with stdin as its command line and stdout collected by a reader thread."""

    def __init__(self, port: int, state_dir: Path) -> None:
        self.state_dir = Path(state_dir)
        self.argv = mavproxy_argv(port, self.state_dir)
        env = dict(os.environ, PYTHONUNBUFFERED="1")
        self.proc = subprocess.Popen(self.argv, stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                     stderr=subprocess.STDOUT, text=True, cwd=self.state_dir, env=env)
        self.lines: list[str] = []
        self._lock = threading.Lock()
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            with self._lock:
                self.lines.append(line.rstrip("\n"))
            logger.debug("mavproxy: %s", line.rstrip())

    def output(self) -> list[str]:
        """Every line MAVProxy printed so far."""
        with self._lock:
            return list(self.lines)

    def send(self, command: str) -> int:
        """Type one command; the number of output lines before it (for wait_for's `start`)."""
        n = len(self.output())
        assert self.proc.stdin is not None
        self.proc.stdin.write(command + "\n")
        self.proc.stdin.flush()
        logger.info("mavproxy <- %s", command)
        return n

    def wait_for(self, text: str, timeout: float, start: int = 0) -> str | None:
        """The first output line from index `start` on containing text, within timeout [s] (None if none)."""
        t_end = time.monotonic() + timeout
        while time.monotonic() < t_end:
            hit = next((ln for ln in self.output()[start:] if text in ln), None)
            if hit is not None:
                return hit
            if self.proc.poll() is not None:
                return None
            time.sleep(0.05)
        return None

    def close(self, timeout: float = 5.0) -> None:
        """End of input (MAVProxy stops on EOF); killed if it has not exited within timeout [s]."""
        try:
            if self.proc.stdin is not None:
                self.proc.stdin.close()
            self.proc.wait(timeout)
        except (OSError, subprocess.TimeoutExpired):
            self.proc.kill()
            self.proc.wait(timeout)
        self._reader.join(timeout)
