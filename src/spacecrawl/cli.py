"""The `spacecrawl` command. Each pipeline stage registers its own sub-commands in its
`commands.py` (robot, planner, evaluate, learn); this file only dispatches and turns
user-facing errors into one line and a non-zero exit."""

from __future__ import annotations

import argparse
import importlib
import sys

from spacecrawl.errors import SpacecrawlError

# module -> provides register(subparsers)
COMMAND_MODULES = (
    "spacecrawl.robot.commands",
    "spacecrawl.planner.commands",
    "spacecrawl.evaluate.commands",
    "spacecrawl.learn.commands",
    "spacecrawl.reproduce",
    "spacecrawl.view.commands",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(prog="spacecrawl", description="Plan and control free-flying multi-arm robots "
                                     "crawling over a spacecraft hull (plan, track, train, reproduce).")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for name in COMMAND_MODULES:
        try:
            mod = importlib.import_module(name)
        except ModuleNotFoundError as e:
            if e.name == name:  # stage not built yet
                continue
            raise
        mod.register(sub)
    return parser


def main(argv: list[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    if not getattr(args, "func", None):
        parser.print_help()
        return 2
    if getattr(args, "renders", True) is False:
        import spacecrawl

        if spacecrawl.GL_DEFAULTED:  # nothing to render: MuJoCo imports no OpenGL backend
            import os

            os.environ["MUJOCO_GL"] = "disable"
    try:
        code = int(args.func(args) or 0)
        if code == 0 and getattr(args, "view", False):  # `track --view`: the folder it wrote, in the browser
            from spacecrawl.view.commands import serve

            serve(args.out, port=args.port)
        return code
    except SpacecrawlError as e:
        print(f"spacecrawl: error: {e}", file=sys.stderr)
        return 1
    except KeyboardInterrupt:
        print("spacecrawl: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (`spacecrawl robot show | head`): stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())  # so the exit flush cannot fail again
        return 141  # 128 + SIGPIPE, as a shell reports a command stopped by a closed pipe


if __name__ == "__main__":
    sys.exit(main())
