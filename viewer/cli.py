"""Command line: `viewer COMMAND ...`. Exit codes: 0 success, 1 images differ, 2 bad input,
3 an internal error (a bug: one line; --debug shows the traceback).

Each command lives in its own module, imported only when that command runs (so `compare`
never imports moderngl or trimesh, and `shot` never imports glfw). User errors are one
line on stderr, never a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys
import warnings
from typing import NoReturn

from viewer import __version__
from viewer.errors import ViewerError
from viewer.files import describe

COMMANDS: dict[str, tuple[str, str]] = {
    "shot": ("viewer.shot", "render a scene or mesh to a PNG, headless (EGL or OSMesa)"),
    "show": ("viewer.show", "open a window with keyboard toggles for the model's terms"),
    "compare": (
        "viewer.checking.compare_cli",
        "compare two images, or two folders of them: benign differences vs regressions",
    ),
    "accuracy": ("viewer.checking.accuracy", "error against run time of flat, Gouraud and Phong"),
    "bench": ("viewer.checking.bench", "benchmarks: cold start, frame time, node normals"),
    "export": ("viewer.exporting", "write a scene as one self-contained HTML page (WebGL2)"),
}


class _Parser(argparse.ArgumentParser):
    """Usage errors are one line too (exit 2), pointing at --help instead of dumping usage."""

    def error(self, message: str) -> NoReturn:
        self.exit(2, f"{self.prog}: error: {message} (see '{self.prog} --help')\n")

    def parse_known_args(self, args=None, namespace=None):  # noqa: ANN001, ANN201
        return super().parse_known_args(self._joined(args), namespace)

    def _joined(self, args: list[str] | None) -> list[str] | None:
        """`--eye -0.3,0.2,4` and `--up -z` as `--eye=-0.3,0.2,4`: argparse takes a value
        with a leading minus for an option and says "expected one argument", so a vector
        flag (its type marked `takes_negative`) gets its next word whatever it starts with."""
        if args is None:
            return None
        flags = {
            o
            for a in self._actions
            if getattr(a.type, "takes_negative", False)
            for o in a.option_strings
        }
        out: list[str] = []
        it = iter(args)
        for word in it:
            if word == "--":
                out += [word, *it]
                break
            if word in flags:
                value = next(it, None)
                if value is None:
                    out.append(word)
                    break
                word = f"{word}={value}"
            out.append(word)
        return out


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
    debug = "--debug" in rest
    try:
        try:
            module = importlib.import_module(COMMANDS[name][0])
        except ModuleNotFoundError as e:
            if e.name != COMMANDS[name][0]:
                raise
            raise ViewerError(f"the {name} command is not part of this installation") from None
        parser = _Parser(prog=f"viewer {name}", description=COMMANDS[name][1])
        module.add_arguments(parser)
        parser.add_argument(
            "--debug", action="store_true", help="on an internal error, print its traceback"
        )
        args = parser.parse_args(rest)
        args.argv = ["viewer", *argv]
        debug = args.debug
        with warnings.catch_warnings():
            if not debug:
                _one_line_warnings()
            return int(module.run(args) or 0)
    except ViewerError as e:
        _error(name, str(e))
        return e.exit_code
    except KeyboardInterrupt:
        return 130
    except MemoryError:
        _error(name, "out of memory; try a smaller size, fewer samples or a decimated mesh")
        return 2
    except BrokenPipeError:
        # `viewer shot --explain | head`: the reader left; not an error of ours.
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    except OSError as e:  # a file the user named: the output path, a folder, a full disk
        where = f"{describe(e.filename)}: " if e.filename is not None else ""
        _error(name, f"{where}{e.strerror or e}")
        return 2
    except Exception as e:  # noqa: BLE001 (the last line of defence: one line, never a trace)
        if debug:
            raise
        what = f"{type(e).__name__}: {e}" if str(e) else type(e).__name__
        _error(
            name,
            f"internal error ({what}); this is a bug: please report it with the command "
            "line and the input (see the README's 'Reporting a bug'); --debug shows the "
            "traceback",
        )
        return INTERNAL_ERROR


INTERNAL_ERROR = 3  # not the user's input: a bug of ours


def _error(name: str, message: str) -> None:
    print(f"viewer {name}: error: {describe(message)}", file=sys.stderr)


def _one_line_warnings() -> None:
    """Python warnings (numpy's RuntimeWarnings above all) never print their own text: the
    arithmetic they report is either handled or refused with a line naming the key, so they
    are dropped; any other warning becomes one `viewer: warning:` line."""
    from viewer.errors import warn

    def show(message, category, filename, lineno, file=None, line=None) -> None:  # noqa: ANN001
        if not issubclass(category, RuntimeWarning):
            warn(f"{category.__name__}: {message}")

    warnings.simplefilter("default")
    warnings.showwarning = show


def entry() -> NoReturn:
    """The `viewer` program (the console script and `python -m viewer`): main(), then out."""
    if sys.argv[1:2] == ["shot"]:
        reuse_freed_memory()
    leave(main())


# glibc's mallopt parameters, and the largest block the heap may serve on a 64-bit system
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_HEAP_BLOCK = 32 << 20
_KEEP = (1 << 31) - 1


def reuse_freed_memory() -> bool:
    """Let this process reuse the memory it frees instead of handing it back and faulting
    fresh pages in again (glibc only; True where it took effect).

    By default glibc maps each block above 128 KiB on its own and unmaps it when freed, and
    trims the heap's top: a shot's arrays (16-42 MB at 1.3M cells) and llvmpipe's scene
    memory are then zero-filled page by page each time. Blocks up to 32 MiB now come from
    the heap and freed memory stays for the next allocation. `viewer shot` on trimesh's
    1.3M-cell PLY with node normals: 0.937x the time (11 interleaved rounds); through
    GLIBC_TUNABLES the same settings gave 0.923x, 0.946x with every default and 1.011x at
    81,920 cells; peak RSS 318-354 against 354 MiB, and 443 against 478 MiB
    (docs/benchmarks.md, "Round four"). Set for `viewer shot` only: a short process whose
    peak is what it holds anyway, not a long-lived window."""
    if not hasattr(os, "confstr"):
        return False
    try:
        if not (os.confstr("CS_GNU_LIBC_VERSION") or "").startswith("glibc"):
            return False
        import ctypes

        mallopt = ctypes.CDLL(None).mallopt
    except (OSError, ValueError, AttributeError):
        return False
    mallopt.argtypes, mallopt.restype = [ctypes.c_int, ctypes.c_int], ctypes.c_int
    return bool(mallopt(_M_MMAP_THRESHOLD, _HEAP_BLOCK) and mallopt(_M_TRIM_THRESHOLD, _KEEP))


def leave(code: int) -> NoReturn:
    """sys.exit(code) without the interpreter's teardown, where nothing needs it.

    After a shot's PNG is on disk, a normal exit still frees every object and module and
    runs Mesa's and LLVM's destructors for a GL context the process takes with it: 25-30 ms
    of a 0.2-0.5 s shot (benchmarks/exit_cost.py). What a normal exit does that matters
    is done first: stdout and stderr are flushed and the atexit handlers run (logging's,
    multiprocessing's, weakref.finalize's). The normal exit is kept wherever more could be
    pending: a non-daemon thread still alive (threading's own exit hooks, as
    concurrent.futures registers, run only then), a profiler or tracer attached (cProfile
    writes its file after the program returns), `python -i`, or a stream that cannot be
    flushed (Python then reports it). mypy leaves the same way."""
    import atexit
    import threading

    main_thread = threading.main_thread()
    pending = any(t is not main_thread and not t.daemon for t in threading.enumerate())
    if pending or sys.flags.inspect or sys.getprofile() or sys.gettrace():
        sys.exit(code)
    if not _flushed():
        sys.exit(code)  # Python's own exit reports the stream and sets the status
    atexit._run_exitfuncs()  # noqa: SLF001 (what Py_Finalize runs; not run again below)
    if not _flushed():  # what the handlers printed
        code = code or 120  # Python's status when its exit cannot flush stdout
    os._exit(code)


def _flushed() -> bool:
    """stdout and stderr flushed; False where one cannot be (a closed pipe, a closed file)."""
    try:
        for stream in (sys.stdout, sys.stderr):
            if stream is not None:
                stream.flush()
    except (OSError, ValueError):
        return False
    return True


if __name__ == "__main__":  # pragma: no cover
    entry()
