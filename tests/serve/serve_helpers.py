"""A map server on a free local port, in a thread, for the serve tests."""

import contextlib
import threading
import time


@contextlib.contextmanager
def running_server(db, **kwargs):
    """``roadmetry serve``'s application over ``db`` on 127.0.0.1:<free port>; yields
    its base URL."""
    import uvicorn

    from roadmetry.serve.app import create_app, listen
    from roadmetry.serve.network import NetworkView

    view = NetworkView(str(db))
    app = create_app(view, **kwargs)
    sock = listen("127.0.0.1", 0)
    server = uvicorn.Server(uvicorn.Config(app, log_level="warning"))
    thread = threading.Thread(target=server.run, kwargs={"sockets": [sock]}, daemon=True)
    thread.start()
    deadline = time.monotonic() + 30
    while not server.started:
        assert time.monotonic() < deadline, "the map server did not start"
        time.sleep(0.05)
    try:
        yield f"http://127.0.0.1:{sock.getsockname()[1]}"
    finally:
        server.should_exit = True
        thread.join(10)
        view.close()


#: Chromium's flags for WebGL without a GPU (SwiftShader), headless.
CHROMIUM_ARGS = ["--no-sandbox", "--use-angle=swiftshader", "--enable-unsafe-swiftshader",
                 "--ignore-gpu-blocklist", "--disable-background-networking",
                 "--disable-component-update", "--no-first-run"]
