"""The meshcat server process, listening on one address (run by :class:`.server.MeshcatServer`).

meshcat's own server (``meshcat.servers.zmqserver``) binds its web server to every interface:
its bridge calls Tornado's ``listen(port)`` without an address. This process runs the same bridge
with an application whose ``listen`` binds the given address, keeps the ZeroMQ socket (which only
the local visualizer connects to) on 127.0.0.1, prints ``zmq_url=``, ``web_url=`` and ``port=``
lines for its parent, and exits when its parent process is gone.

Usage: ``python -m redundant_mbd.viz._bridge --host 127.0.0.1 --port 7000``
"""

from __future__ import annotations

import argparse
import errno
import functools
import os
import socket
import sys

import tornado.ioloop
import tornado.web
from meshcat.servers.zmqserver import ZMQWebSocketBridge

#: How many ports after the requested one are tried when it is in use.
PORT_ATTEMPTS = 100


def _free_port(host: str, first: int) -> int:
    """The first port from ``first`` on that ``host`` can listen on."""
    for port in range(first, first + PORT_ATTEMPTS):
        for family, kind, proto, _, address in socket.getaddrinfo(
            host, port, type=socket.SOCK_STREAM, flags=socket.AI_PASSIVE
        ):
            with socket.socket(family, kind, proto) as probe:
                probe.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
                try:
                    probe.bind(address)
                except OSError as exc:
                    if exc.errno != errno.EADDRINUSE:  # not this machine's address, ...
                        raise OSError(f"cannot listen on {host}: {exc.strerror}") from None
                    break
        else:
            return port
    raise OSError(f"no free port in {first}..{first + PORT_ATTEMPTS - 1} on {host}")


def url_host(host: str) -> str:
    """The host part of a URL that reaches a server listening on ``host``."""
    if host in ("", "0.0.0.0", "::"):  # every interface: this machine reaches it on loopback
        return "127.0.0.1"
    return f"[{host}]" if ":" in host else host


class _Bridge(ZMQWebSocketBridge):
    """meshcat's bridge whose web server listens on ``address`` only."""

    def __init__(self, address: str, port: int) -> None:
        self.address = address
        super().__init__(host="127.0.0.1", port=port)  # the host of the ZeroMQ socket
        self.web_url = f"http://{url_host(address)}:{self.fileserver_port}/static/"

    def make_app(self) -> tornado.web.Application:
        app = super().make_app()  # meshcat's routes, unchanged
        app.listen = functools.partial(app.listen, address=self.address)
        return app


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--host", default="127.0.0.1", help="address of the web server")
    parser.add_argument("--port", type=int, default=7000, help="first port to try")
    args = parser.parse_args()
    parent = os.getppid()
    try:
        bridge = _Bridge(args.host, _free_port(args.host, args.port))
    except OSError as exc:  # one line for the parent to report
        print(exc, file=sys.stderr)
        sys.exit(1)
    print(f"zmq_url={bridge.zmq_url}")
    print(f"web_url={bridge.web_url}")
    print(f"port={bridge.fileserver_port}", flush=True)
    # Nothing more for the parent to read: stdout goes nowhere from here on.
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())

    def parent_gone() -> None:
        if os.getppid() != parent:
            tornado.ioloop.IOLoop.current().stop()

    tornado.ioloop.PeriodicCallback(parent_gone, 1000).start()
    try:
        bridge.run()
    except KeyboardInterrupt:
        pass


if __name__ == "__main__":
    main()
