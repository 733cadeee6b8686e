"""`spacecrawl view DIR`: serve a plan, a tracking run or a faults run to a web browser."""

from __future__ import annotations

import argparse
from pathlib import Path

DEFAULT_PORT = 8080  # viser's own default


def register(sub: argparse._SubParsersAction) -> None:
    v = sub.add_parser("view", help="open a plan, tracking run or faults run in an interactive 3D viewer (browser)",
                       description="Serve DIR (written by `spacecrawl plan`, `track` or `faults`) as a 3D scene: "
                                   "the robot, the plan beside it, pad forces, thrust, dock events and the "
                                   "error curves, with a time slider. Open the printed URL in a browser.")
    v.add_argument("dir", metavar="DIR", type=Path, help="a plan, tracking-run or faults-run folder")
    add_server_arguments(v)
    v.add_argument("--screenshot", type=Path, metavar="PNG",
                   help="instead of serving: draw the page in headless Chromium, save it to PNG and exit")
    v.add_argument("--at", type=float, default=0.0, metavar="SECONDS", help="the time shown by --screenshot (default 0)")
    v.add_argument("--run", default=None, help="which run of a faults folder to show first (default: the first)")
    v.set_defaults(func=run)


def add_server_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument("--port", type=int, default=DEFAULT_PORT, help=f"port to serve on (default {DEFAULT_PORT})")
    p.add_argument("--host", default="127.0.0.1",
                   help="address to serve on (default 127.0.0.1, this machine only; 0.0.0.0 serves every interface)")


def run(args: argparse.Namespace) -> int:
    if args.screenshot is not None:
        path = screenshot(args.dir, args.screenshot, at=args.at, run=args.run, host=args.host, port=args.port)
        print(f"wrote {path}")
        return 0
    serve(args.dir, args.host, args.port, run=args.run)
    return 0


def open_viewer(folder: str | Path, host: str = "127.0.0.1", port: int = DEFAULT_PORT, run: str | None = None):
    """A started `Viewer` on `folder`'s recordings, `run` first."""
    from spacecrawl.errors import SpacecrawlError
    from spacecrawl.view.recording import open_folder
    from spacecrawl.view.server import Viewer

    if not 0 <= port <= 65535:
        raise SpacecrawlError(f"--port must be between 0 and 65535 (got {port})")
    recordings = open_folder(folder)  # a folder with nothing to show fails before any server starts
    if run is not None:
        if run not in recordings:
            raise SpacecrawlError(f"no run '{run}' in {folder} (it has: {', '.join(recordings)})")
        recordings = {run: recordings[run], **{k: v for k, v in recordings.items() if k != run}}
    return Viewer(recordings, host=host, port=port, title=f"spacecrawl: {Path(folder).name}")


def serve(folder: str | Path, host: str = "127.0.0.1", port: int = DEFAULT_PORT, run: str | None = None) -> None:
    """Serve `folder` until interrupted."""
    open_viewer(folder, host, port, run).serve_forever()


def screenshot(folder: str | Path, png: str | Path, at: float = 0.0, run: str | None = None,
               host: str = "127.0.0.1", port: int = DEFAULT_PORT) -> Path:
    """`folder` as the browser draws it at time `at`, saved to `png`."""
    from spacecrawl.errors import SpacecrawlError
    from spacecrawl.view.browser import Browser, chromium_problem, save_png

    why = chromium_problem()  # before the recording is loaded
    if why is not None:
        raise SpacecrawlError(f"--screenshot needs a headless browser: {why}")
    viewer = open_viewer(folder, host, port, run)
    try:
        with Browser() as b:
            b.open(viewer.url)
            if not viewer.wait_for_client():
                raise SpacecrawlError(f"the browser did not connect to {viewer.url}")
            viewer.seek(at)
            b.dismiss_notices()
            return save_png(b.settled(), png)
    finally:
        viewer.close()
