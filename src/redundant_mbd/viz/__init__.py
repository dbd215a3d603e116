"""Visualisation of results: meshcat replays (browser) and static HTML pages.

meshcat is imported lazily inside the functions, so that the rest of the library works on a
headless install.
"""

from .meshcat_replay import ReplayScene, build_replay, close_viewer, static_html

__all__ = ["ReplayScene", "build_replay", "close_viewer", "static_html"]
