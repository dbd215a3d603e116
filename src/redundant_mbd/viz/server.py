"""A meshcat server process that listens on loopback only, unless told otherwise.

``meshcat.Visualizer()`` starts meshcat's own server, whose web server (meshcat 0.3.2) listens on
every network interface: anyone on the network could open a replay of the robots, the part's
path and the trajectory. :class:`MeshcatServer` starts the same bridge (:mod:`._bridge`) with its
web server bound to one address, 127.0.0.1 by default, and its ZeroMQ socket always on 127.0.0.1;
the visualizer connects to it through its ``zmq_url``.
"""

from __future__ import annotations

import contextlib
import io
import logging
import subprocess
import sys
import tempfile
import threading
from dataclasses import dataclass, field
from typing import IO, Any

from ..exceptions import RedundantMBDError

logger = logging.getLogger(__name__)

#: The address a replay is served on unless the user names another.
LOOPBACK = "127.0.0.1"
#: The first web server port tried (meshcat's default); the next free one is taken when in use.
DEFAULT_PORT = 7000
#: Seconds to wait for the server process to report its URLs.
START_TIMEOUT = 60.0


@dataclass
class MeshcatServer:
    """A running meshcat server (see :meth:`start`); stop it with :meth:`close` or ``with``.

    Attributes:
        process: The server process.
        host: The address its web server listens on.
        port: Its web server's port.
        requested_port: The port asked for (``port`` differs when that one was in use).
        zmq_url: Where a ``meshcat.Visualizer`` connects (always on 127.0.0.1).
        web_url: The page of the replay.
    """

    process: subprocess.Popen[bytes]
    host: str
    port: int
    requested_port: int
    zmq_url: str
    web_url: str
    _log: IO[bytes] = field(repr=False)

    @classmethod
    def start(
        cls, host: str = LOOPBACK, port: int = DEFAULT_PORT, timeout: float = START_TIMEOUT
    ) -> MeshcatServer:
        """Start a server process whose web server listens on ``host``, from ``port`` on.

        Raises:
            RedundantMBDError: The process did not start or report its URLs within ``timeout``
                seconds (the message carries its last line of output).
        """
        if not 0 < port < 65536:
            raise RedundantMBDError(f"port {port}: must be in 1..65535")
        log = tempfile.TemporaryFile()  # the server's stderr: read back only when it fails
        command = [sys.executable, "-u", "-m", "redundant_mbd.viz._bridge"]
        process = subprocess.Popen(
            [*command, "--host", host, "--port", str(port)],
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=log,
            start_new_session=True,  # a Ctrl-C reaches the command; it stops the server itself
        )
        lines = _read_lines(process, 3, timeout)
        values = dict(line.split("=", 1) for line in lines if "=" in line)
        if not {"zmq_url", "web_url", "port"} <= values.keys():
            _stop(process)
            log.seek(0)
            last = [line for line in log.read().decode(errors="replace").splitlines() if line]
            log.close()
            reason = last[-1] if last else f"no answer within {timeout:g} s"
            raise RedundantMBDError(f"cannot start the meshcat server on {host}: {reason}")
        assert process.stdout is not None
        process.stdout.close()
        server = cls(
            process, host, int(values["port"]), port, values["zmq_url"], values["web_url"], log
        )
        logger.info("meshcat server pid %d listening on %s", process.pid, server.web_url)
        return server

    @property
    def pid(self) -> int:
        return self.process.pid

    @property
    def port_moved(self) -> bool:
        """Whether the requested port was in use (and the server took the next free one)."""
        return self.port != self.requested_port

    def visualizer(self) -> Any:
        """A ``meshcat.Visualizer`` connected to this server."""
        import meshcat

        with contextlib.redirect_stdout(io.StringIO()):  # meshcat prints the URL itself
            return meshcat.Visualizer(zmq_url=self.zmq_url)

    def close(self) -> None:
        """Stop the server process (idempotent)."""
        if _stop(self.process):
            logger.info("meshcat server pid %d stopped", self.pid)
        self._log.close()

    def __enter__(self) -> MeshcatServer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def _read_lines(process: subprocess.Popen[bytes], count: int, timeout: float) -> list[str]:
    """Up to ``count`` lines of the process's stdout, within ``timeout`` seconds."""
    lines: list[str] = []

    def read() -> None:
        assert process.stdout is not None
        for raw in process.stdout:
            lines.append(raw.decode(errors="replace").strip())
            if len(lines) == count:
                return

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    reader.join(timeout)
    return list(lines)


def _stop(process: subprocess.Popen[bytes]) -> bool:
    """Terminate ``process`` (kill it after 5 s) and reap it; True if it was still running."""
    if process.poll() is not None:
        return False
    process.terminate()
    try:
        process.wait(timeout=5)
    except subprocess.TimeoutExpired:
        process.kill()
        process.wait(timeout=5)
    return True
