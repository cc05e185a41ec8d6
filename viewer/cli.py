"""Command line: `viewer COMMAND ...`. Exit codes: 0 success, 1 images differ, 2 bad input.

Each command lives in its own module, imported only when that command runs (so `compare`
never imports moderngl or trimesh, and `shot` never imports glfw). User errors are one
line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys

from viewer import __version__
from viewer.errors import ViewerError

COMMANDS: dict[str, tuple[str, str]] = {
    "shot": ("viewer.shot", "render a scene or mesh to a PNG, headless (EGL or OSMesa)"),
    "show": ("viewer.surfaces.window", "open a window with keyboard toggles for the model's terms"),
    "compare": ("viewer.checking.compare", "compare two images: benign differences vs regressions"),
    "accuracy": ("viewer.checking.accuracy", "error against run time of flat, Gouraud and Phong"),
    "bench": ("viewer.checking.bench", "benchmarks: cold start, frame time, node normals"),
}


class _Parser(argparse.ArgumentParser):
    """Usage errors are one line too (exit 2), pointing at --help instead of dumping usage."""

    def error(self, message: str):  # type: ignore[override]
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")


def _top_parser() -> argparse.ArgumentParser:
    p = _Parser(
        prog="viewer",
        description="Exact, fast mesh viewer: the classic rendering pipeline.",
        epilog="commands:\n"
        + "\n".join(f"  {k:<9} {v[1]}" for k, v in COMMANDS.items())
        + "\n\nrun 'viewer COMMAND --help' for a command's options",
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    p.add_argument("--version", action="version", version=f"viewer {__version__}")
    p.add_argument("command", nargs="?", choices=list(COMMANDS), metavar="COMMAND")
    return p


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] not in COMMANDS:
        top = _top_parser()
        args = top.parse_args(argv)  # handles --help, --version and unknown commands
        top.print_help()
        return 2
    name, rest = argv[0], argv[1:]
    try:
        try:
            module = importlib.import_module(COMMANDS[name][0])
        except ModuleNotFoundError as e:
            if e.name != COMMANDS[name][0]:
                raise
            raise ViewerError(f"the {name} command is not part of this installation") from None
        parser = _Parser(prog=f"viewer {name}", description=COMMANDS[name][1])
        module.add_arguments(parser)
        args = parser.parse_args(rest)
        args.argv = ["viewer", *argv]
        return int(module.run(args) or 0)
    except ViewerError as e:
        print(f"viewer {name}: error: {e}", file=sys.stderr)
        return e.exit_code
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # `viewer shot --explain | head`: the reader left; not an error of ours.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
