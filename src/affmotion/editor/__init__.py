"""The browser editor of ``affmotion edit``: drag keyframes, see the least-distortion motion re-optimised live.

:mod:`affmotion.editor.protocol` holds the editing (an :class:`~affmotion.EditSession`
behind JSON messages, checked like file input, and where files may be written);
:mod:`affmotion.editor.server` serves the page and its websocket (aiohttp,
``pip install 'affmotion[editor]'``); ``static/`` is the page (Canvas2D for
planar motions, three.js with a transform gizmo for spatial ones).
"""

from .protocol import Editor

__all__ = ["Editor"]
