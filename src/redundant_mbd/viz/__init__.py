"""Visualisation of results: meshcat replays (browser) and static HTML pages, and PNG plots
(:mod:`.plots`, which needs matplotlib: ``pip install ".[plots]"``).

meshcat is a required dependency; it and matplotlib are imported only where they are used, so
that importing the library stays fast.
"""

from .._network import is_loopback
from .meshcat_replay import ReplayScene, build_replay, close_viewer, static_html
from .server import MeshcatServer

__all__ = [
    "MeshcatServer",
    "ReplayScene",
    "build_replay",
    "close_viewer",
    "is_loopback",
    "static_html",
]
