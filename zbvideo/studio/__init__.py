"""``zbvideo studio``: a local page to scrub a clip and set λ, directions and keys.

:class:`~zbvideo.studio.session.StudioSession` holds the clip and renders the page's
pictures through :mod:`zbvideo.preview`'s functions; :mod:`zbvideo.studio.server` serves
the page (``static/``) and its API on loopback, behind a token.
"""

from __future__ import annotations

from zbvideo.studio.server import StudioServer, make_server, serve
from zbvideo.studio.session import Key, StudioSession, View, keyframes_toml, open_studio

__all__ = ["Key", "StudioServer", "StudioSession", "View", "keyframes_toml", "make_server",
           "open_studio", "serve"]
