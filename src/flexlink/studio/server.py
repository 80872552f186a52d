"""Serving the studio page with Bokeh's server (Tornado), on 127.0.0.1 unless asked otherwise.

Remote binding (``allow_remote``) needs a token: the page is served only to requests
that carry ``?token=...``; every other request gets a page saying so, without any of
the studio's controls.
"""

from __future__ import annotations

import secrets
import socket
from collections.abc import Callable
from pathlib import Path

from flexlink.studio.live import LiveDesigner


def free_port(host: str = "127.0.0.1") -> int:
    """A TCP port that is free on ``host`` now."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind((host, 0))
        return int(s.getsockname()[1])


def _authorised(doc, token: str | None) -> bool:
    if token is None:
        return True
    args = doc.session_context.request.arguments if doc.session_context else {}
    given = [v.decode() if isinstance(v, bytes) else str(v) for v in args.get("token", [])]
    return any(secrets.compare_digest(g, token) for g in given)


def make_app(designer_factory: Callable[[], LiveDesigner], out_dir: Path, token: str | None = None):
    """A Bokeh ``Application`` whose sessions each get a ``StudioPage`` on a designer of their own."""
    from bokeh.application import Application
    from bokeh.application.handlers.function import FunctionHandler
    from bokeh.models import Div

    from flexlink.studio.page import StudioPage

    def build(doc) -> None:
        doc.title = "flexlink studio"
        if not _authorised(doc, token):
            doc.add_root(Div(text="<h3>flexlink studio: this address needs ?token=... (printed at start)</h3>"))
            return
        page = StudioPage(doc, designer_factory(), out_dir)
        doc.add_root(page.root)
        doc.studio_page = page  # for tests that drive the server in-process

    return Application(FunctionHandler(build))


def serve(
    designer_factory: Callable[[], LiveDesigner],
    out_dir: Path,
    port: int = 0,
    allow_remote: bool = False,
    on_ready: Callable[[str], None] | None = None,
) -> None:
    """Serve until interrupted; ``on_ready(url)`` is called once the server listens."""
    from bokeh.server.server import Server

    host = "0.0.0.0" if allow_remote else "127.0.0.1"
    port = port or free_port(host if not allow_remote else "")
    token = secrets.token_urlsafe(16) if allow_remote else None
    origins = ["*"] if allow_remote else [f"127.0.0.1:{port}", f"localhost:{port}"]
    server = Server(
        {"/": make_app(designer_factory, out_dir, token)},
        port=port,
        address=host,
        allow_websocket_origin=origins,
        num_procs=1,
    )
    server.start()
    shown = "127.0.0.1" if not allow_remote else socket.gethostname()
    url = f"http://{shown}:{port}/" + (f"?token={token}" if token else "")
    if on_ready is not None:
        server.io_loop.add_callback(on_ready, url)
    server.io_loop.start()
