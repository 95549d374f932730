"""The web server of ``affmotion edit``: one page, one websocket, a random token in every URL.

Built on aiohttp (``pip install 'affmotion[editor]'``): one well-kept
package that is both the HTTP server and the websocket endpoint, with limits
on request and message sizes built in, so the editor needs no separate ASGI
server, websocket library or framework. Every URL starts with
``/<token>/``, a random secret made at start and printed with the address:
the page, its static files (relative URLs, so they carry the token), the
websocket ``/<token>/ws`` and the read-only JSON views ``/<token>/api/state``,
``/<token>/api/motion`` and ``/<token>/api/keyframes``. Anything else gets 403
(no token) or 404. The server binds to 127.0.0.1 unless told otherwise.
A websocket whose ``Origin`` is not this server is refused (403) too.

The editing itself is :class:`affmotion.editor.protocol.Editor`; the server
runs its messages one at a time (the page sends the next move of a drag when
the last reply came, so moves never queue up) and sends every new state to
every page. Besides, in the background: after a move that re-optimised only a
window of keyframes, the whole problem (:meth:`Editor.settle`, in a worker
thread; a newer edit cancels it) whose result replaces the motion on every
page; and after every change the recovery file (:meth:`Editor.autosave`, at
most every :data:`AUTOSAVE_SECONDS`). Ctrl-C finishes the problem and saves
before the server exits (:func:`run`).
"""

from __future__ import annotations

import asyncio
import hmac
import json
import secrets
import sys
import webbrowser
from importlib import resources
from typing import Any

from ..io import json_text
from ..io.atomic import clear_interrupt
from .protocol import Editor

__all__ = ["AUTOSAVE_SECONDS", "MAX_MESSAGE_BYTES", "make_app", "run"]

MAX_MESSAGE_BYTES = 256 * 1024  # a websocket message or request body at most
AUTOSAVE_SECONDS = 0.3  # changes within this time are autosaved together (a drag writes a few times a second)
_STATIC_TYPES = {".html": "text/html", ".js": "text/javascript", ".css": "text/css", ".txt": "text/plain"}


def aiohttp_modules():
    try:
        from aiohttp import WSMsgType, web
    except ImportError as error:  # pragma: no cover - depends on the installation
        raise ImportError("affmotion edit needs aiohttp: pip install 'affmotion[editor]'") from error
    return web, WSMsgType


def _static_file(name: str) -> bytes | None:
    """A file of the page (``static/...``), or None for a name outside it."""
    parts = name.split("/")
    if not name or any(part in ("", ".", "..") or part.startswith(".") for part in parts):
        return None
    node = resources.files("affmotion.editor").joinpath("static", *parts)
    return node.read_bytes() if node.is_file() else None


def _guard(web, token: str):
    """The middleware that answers 403 to any path not starting with ``/<token>/``."""

    @web.middleware
    async def guard(request, handler):
        parts = request.path.split("/", 2)
        given = parts[1] if len(parts) > 1 else ""
        if not hmac.compare_digest(given.encode(), token.encode()):
            return web.Response(status=403, text="affmotion edit: this address needs the token printed at start\n")
        return await handler(request)

    return guard


def _page_handlers(web):
    """The handlers of the page (``/``) and of its static files (``/static/{name}``)."""

    async def page(request):
        return web.Response(body=_static_file("index.html"), content_type="text/html")

    async def static(request):
        name = request.match_info["name"]
        body = _static_file(name)
        if body is None:
            raise web.HTTPNotFound()
        suffix = "." + name.rsplit(".", 1)[-1] if "." in name else ""
        return web.Response(body=body, content_type=_STATIC_TYPES.get(suffix, "application/octet-stream"))

    return page, static


def _api_handler(web, editor: Editor):
    """The handler of the read-only JSON views ``/api/state``, ``/api/motion`` and ``/api/keyframes``."""

    def as_json(data: Any, text: str | None = None):
        return web.Response(
            text=text if text is not None else json_text(data, indent=None), content_type="application/json"
        )

    async def api(request):
        what = request.match_info["what"]
        if what == "state":
            return as_json(editor.state(baseline=False))
        if what == "motion":
            return as_json(None, editor.motion_json())
        if what == "keyframes":
            keys = editor.session.keyframes
            return as_json({"times": keys.times.tolist(), "matrices": keys.matrices.tolist()})
        raise web.HTTPNotFound()

    return api


class _Live:
    """The server's side of the session: the open pages, the lock, the background settle and autosave."""

    def __init__(self, editor: Editor) -> None:
        self.editor = editor
        self.sockets: set = set()
        self.lock = asyncio.Lock()
        self.tasks: dict[str, asyncio.Task] = {}
        self.closing = False

    async def answer(self, ws, text: str) -> None:
        """Handle one websocket text message: the reply to the sender, a new state to every page."""
        try:
            parsed = json.loads(text)
        except (ValueError, RecursionError):  # not JSON, or nested beyond the parser's recursion
            await ws.send_str(json_text({"type": "error", "message": "Expected a JSON message.", "seq": None}))
            return
        async with self.lock:
            session = self.editor.session
            before = (session.keyframes, session.motion)
            reply = await asyncio.to_thread(self.editor.handle, parsed) if _slow(parsed) else self.editor.handle(parsed)
            changed = before[0] is not session.keyframes or before[1] is not session.motion or reply["type"] == "saved"
            await self.send(reply, ws)
        if changed:
            self.start("settle", self.settle)
            self.start("autosave", self.autosave)

    async def send(self, reply: dict, ws) -> None:
        """The reply to ``ws``; a state to every page too (the others without the sender's ``seq``)."""
        text = json_text(reply, indent=None)
        if reply["type"] != "state":
            await ws.send_str(text)
            return
        others = json_text(reply | {"seq": None}, indent=None) if reply.get("seq") is not None else text
        for socket in list(self.sockets):
            try:
                await socket.send_str(text if socket is ws else others)
            except (ConnectionError, RuntimeError):  # a page that has just gone
                self.sockets.discard(socket)

    def start(self, name: str, job) -> None:
        if self.closing or (name in self.tasks and not self.tasks[name].done()):
            return
        self.tasks[name] = asyncio.get_running_loop().create_task(job())

    async def settle(self) -> None:
        """Finish the whole problem in a worker thread until it is settled; send the result to every page."""
        while not self.editor.session.settled and not self.closing:
            done = await asyncio.to_thread(self.editor.settle, lambda: self.closing)
            if done:
                async with self.lock:
                    await self.send(self.editor.update() | {"seq": None}, None)
            else:
                await asyncio.sleep(0.05)  # a newer edit superseded it: start again from that

    async def autosave(self) -> None:
        await asyncio.sleep(AUTOSAVE_SECONDS)
        try:
            await asyncio.to_thread(self.editor.autosave)
        except OSError as error:  # a full disk, say: tell the pages, keep serving
            text = json_text({"type": "error", "message": f"Autosave failed: {error}", "seq": None}, indent=None)
            for socket in list(self.sockets):
                await socket.send_str(text)


def _slow(message: object) -> bool:
    """Whether a message rebuilds the session (seconds on thousands of keyframes): run off the event loop."""
    return isinstance(message, dict) and message.get("type") in (
        "insert",
        "remove",
        "retime",
        "configure",
        "save",
        "export",
    )


def _socket_handler(web, WSMsgType, live: _Live):
    """The handler of the websocket ``/ws``: the setup and state first, then a reply to each message."""

    async def socket(request):
        origin = request.headers.get("Origin")
        if origin is not None and origin not in (f"http://{request.host}", f"https://{request.host}"):
            return web.Response(status=403, text="affmotion edit: websocket from another origin refused\n")
        ws = web.WebSocketResponse(max_msg_size=MAX_MESSAGE_BYTES, heartbeat=30.0)
        await ws.prepare(request)
        await ws.send_str(json_text(live.editor.setup(), indent=None))
        async with live.lock:
            await ws.send_str(json_text(live.editor.state(), indent=None))
            live.sockets.add(ws)
        try:
            async for message in ws:
                if message.type == WSMsgType.TEXT:
                    await live.answer(ws, message.data)
                elif message.type == WSMsgType.BINARY:
                    await ws.send_str(json_text({"type": "error", "message": "Expected a text message.", "seq": None}))
                elif message.type == WSMsgType.ERROR:
                    break
        finally:
            live.sockets.discard(ws)
        return ws

    return socket


def make_app(editor: Editor, token: str):
    """The aiohttp application serving ``editor`` under ``/<token>/``."""
    web, WSMsgType = aiohttp_modules()
    live = _Live(editor)
    page, static = _page_handlers(web)
    app = web.Application(middlewares=[_guard(web, token)], client_max_size=MAX_MESSAGE_BYTES)
    app["live"] = live
    prefix = f"/{token}"
    app.router.add_get(prefix + "/", page)
    app.router.add_get(prefix + "/ws", _socket_handler(web, WSMsgType, live))
    app.router.add_get(prefix + "/api/{what}", _api_handler(web, editor))
    app.router.add_get(prefix + "/static/{name:.+}", static)
    return app


async def _serve(editor: Editor, host: str, port: int, open_browser: bool, token: str) -> None:
    web, _ = aiohttp_modules()
    app = make_app(editor, token)
    runner = web.AppRunner(app, access_log=None)
    await runner.setup()
    site = web.TCPSite(runner, host, port)
    await site.start()
    bound = runner.addresses[0][1] if runner.addresses else port
    shown = f"[{host}]" if ":" in host else host
    url = f"http://{shown}:{bound}/{token}/"
    print(f"affmotion edit: serving on {url}  (Ctrl-C to stop)", flush=True)
    if open_browser:
        webbrowser.open(url)
    try:
        await asyncio.Event().wait()
    finally:
        app["live"].closing = True  # a settle running in its thread stops at its next Newton step
        await runner.cleanup()


def run(editor: Editor, *, host: str = "127.0.0.1", port: int = 0, open_browser: bool = True) -> None:
    """Serve the editor until interrupted; then save (:func:`save_on_exit`) and let KeyboardInterrupt propagate."""
    token = secrets.token_urlsafe(24)
    if sys.platform == "win32":  # pragma: no cover
        asyncio.set_event_loop_policy(asyncio.WindowsSelectorEventLoopPolicy())
    try:
        asyncio.run(_serve(editor, host, port, open_browser, token))
    except KeyboardInterrupt:
        save_on_exit(editor)
        raise


def save_on_exit(editor: Editor) -> None:
    """At Ctrl-C: the unsaved keyframes to the recovery file and the optimal motion to the ``-o`` file
    (unless that is a file this session did not write); without unsaved edits, remove the recovery file."""
    if not editor.unsaved:
        editor.discard_recovery()
        return
    # The command line's SIGINT handler stops every write after Ctrl-C (a swallowed interrupt must not
    # commit a half-made file); these writes are what Ctrl-C asks of the editor, so they go ahead.
    clear_interrupt()
    editor.settle()
    kept = editor.autosave()
    if kept is not None:
        print(f"affmotion edit: the edited keyframes are in {kept} (--resume continues them)", file=sys.stderr)
    out = editor.output
    if out is not None and (not out.exists() or out in editor.written):
        reply = editor.handle({"type": "save", "what": "motion", "path": str(out), "overwrite": True})
        if reply["type"] == "saved":
            print(f"affmotion edit: the motion is in {reply['path']}", file=sys.stderr)
