"""The replay's meshcat server: it listens on loopback only, moves to a free port, and is gone when
the command ends. Only the processes the command itself started are looked at (by PID)."""

from __future__ import annotations

import logging
import os
import re
import signal
import socket
import subprocess
import sys
import time

import pytest

from conftest import (
    FANBLADE,
    HAS_PROC_NET,
    alive,
    cli_process,
    listening_sockets,
    reachable_from_network,
)
from redundant_mbd import MBDSettings, solve_mbd
from redundant_mbd.cli import main
from redundant_mbd.results import result_to_dict, write_json_atomic
from redundant_mbd.viz import MeshcatServer, is_loopback

pytestmark = pytest.mark.skipif(
    not HAS_PROC_NET, reason="reads listening sockets from Linux's /proc"
)


@pytest.fixture(scope="module")
def result_file(tmp_path_factory, scene, guesses):
    result = solve_mbd(scene.problem, guesses[0].theta0, MBDSettings(steps=3, samples=16), rng=0)
    doc = result_to_dict(result, scene.problem, str(FANBLADE), scene.tool_angles[0], 0)
    return write_json_atomic(doc, tmp_path_factory.mktemp("res") / "r.json")


def test_proc_parser_reads_a_known_socket():
    """The /proc reader itself, on a socket this test opens (IPv4 and, where there is one, IPv6)."""
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        sock.listen()
        assert ("127.0.0.1", sock.getsockname()[1]) in listening_sockets(os.getpid())
    if socket.has_ipv6:
        try:
            six = socket.socket(socket.AF_INET6)
            six.bind(("::1", 0))
        except OSError:
            return  # no IPv6 loopback on this machine
        with six:
            six.listen()
            assert ("::1", six.getsockname()[1]) in listening_sockets(os.getpid())


def test_live_replay_listens_on_loopback_only_and_leaves_nothing(result_file):
    proc = cli_process("replay", str(result_file), "--hold", "120")
    try:
        assert proc.stdout is not None
        line = proc.stdout.readline()
        match = re.search(r"at http://127\.0\.0\.1:(\d+)/static/ .*server pid (\d+)\)", line)
        assert match, (line, proc.stderr.read() if proc.poll() is not None else "")
        port, pid = int(match.group(1)), int(match.group(2))
        sockets = listening_sockets(pid)
        assert ("127.0.0.1", port) in sockets  # the web server
        assert len(sockets) >= 2  # and the ZeroMQ socket
        public = [(a, p) for a, p in sockets if reachable_from_network(a)]
        assert not public, f"the replay server listens on {public}"
        proc.send_signal(signal.SIGINT)  # Ctrl-C
        assert proc.wait(timeout=30) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert not alive(pid)


def test_html_replay_stops_the_server_it_started(result_file, tmp_path, caplog):
    caplog.set_level(logging.INFO, logger="redundant_mbd.viz.server")
    html = tmp_path / "replay.html"
    assert main(["replay", str(result_file), "--html", str(html)]) == 0
    started = [r for r in caplog.records if "listening on" in r.getMessage()]
    assert len(started) == 1
    pid = int(re.search(r"pid (\d+)", started[0].getMessage()).group(1))
    assert any(f"pid {pid} stopped" in r.getMessage() for r in caplog.records)
    assert not alive(pid)


def test_a_port_in_use_moves_to_the_next_free_one():
    with socket.socket() as taken:
        taken.bind(("127.0.0.1", 0))
        taken.listen()
        port = taken.getsockname()[1]
        with MeshcatServer.start(port=port) as server:
            assert server.port_moved and server.port > port
            assert server.web_url == f"http://127.0.0.1:{server.port}/static/"
            assert ("127.0.0.1", server.port) in listening_sockets(server.pid)
            pid = server.pid
    assert not alive(pid)


def test_the_server_exits_when_its_parent_dies(tmp_path):
    """A command killed without a chance to clean up (SIGKILL) leaves no server behind."""
    script = (
        "from redundant_mbd.viz import MeshcatServer\n"
        "import time\n"
        "s = MeshcatServer.start()\n"
        "print(s.pid, flush=True)\n"
        "time.sleep(120)\n"
    )
    parent = subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True)
    assert parent.stdout is not None
    pid = int(parent.stdout.readline())
    assert alive(pid)
    parent.kill()
    parent.wait()
    deadline = time.monotonic() + 20
    while alive(pid) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not alive(pid)


def test_host_option(result_file, tmp_path, capsys):
    assert is_loopback("127.0.0.1") and is_loopback("::1") and is_loopback("localhost")
    assert not is_loopback("0.0.0.0") and not is_loopback("::") and not is_loopback("10.1.2.3")
    assert is_loopback("::ffff:127.0.0.1") and not is_loopback("::ffff:10.1.2.3")
    assert not is_loopback("ray-head.local")  # a host name may resolve to any interface
    html = tmp_path / "x.html"
    code = main(["replay", str(result_file), "--html", str(html), "--host", "0.0.0.0"])
    assert code == 2 and "--host applies to a live replay" in capsys.readouterr().err
    assert not html.exists()
