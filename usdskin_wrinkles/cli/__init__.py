"""The ``usdskin-wrinkles`` command line.

Each subcommand lives in its own module ``usdskin_wrinkles/cli/<name>_cmd.py``
exposing ``register(subparsers)``; the parser's ``func`` default receives the
parsed ``argparse.Namespace``. Every subcommand is a thin shell over a Python
function with the same parameters, and imports that function (and with it pxr,
numpy...) only when it runs, so ``--help`` and the light commands start fast.

Global flags (``-q``/``-v``, ``--json``) are accepted before and after the
subcommand. With ``--json`` a subcommand writes exactly one JSON document to
stdout (:mod:`usdskin_wrinkles.cli.output`), also on failure; logs and progress
always go to stderr. Piped stderr gets level-prefixed log lines
(``INFO: bake 12/30 frames (40%)``), a terminal a progress bar.
"""

from __future__ import annotations

import argparse
import contextlib
import importlib
import logging
import os
import signal
import sys
import threading
from collections.abc import Sequence

from usdskin_wrinkles import PxrUnavailable, __version__
from usdskin_wrinkles.core.errors import Interrupted, UsageError, WrinkleError
from usdskin_wrinkles.core.signals import signals_deferred

SUBCOMMANDS = ("apply", "inspect", "validate", "micro", "process", "simulate", "render",
               "plugin-path", "discover")

# options whose value may start with '-' (negative numbers: --points "-3,7,1")
VALUE_OPTIONS = frozenset({"--points", "--uv-points", "--path", "--set", "--frames", "--time",
                           "--light-dir", "--view-dir"})

log = logging.getLogger("usdskin_wrinkles")


class _ArgumentError(Exception):
    def __init__(self, parser: argparse.ArgumentParser, message: str) -> None:
        super().__init__(message)
        self.parser = parser


class _Parser(argparse.ArgumentParser):
    """Raises instead of exiting, so ``main`` can answer ``--json`` runs with JSON."""

    def error(self, message: str):  # type: ignore[override]
        raise _ArgumentError(self, message)


def add_global_flags(parser: argparse.ArgumentParser, suppress: bool) -> None:
    """``-q``/``-v``/``--json``; on subparsers with ``SUPPRESS`` defaults so that a flag
    given before the subcommand is not reset by the subparser."""
    default = argparse.SUPPRESS if suppress else False
    group = parser.add_argument_group("global options")
    group.add_argument("-q", "--quiet", action="store_true", default=default,
                       help="only print errors")
    group.add_argument("-v", "--verbose", action="store_true", default=default,
                       help="print debug detail")
    group.add_argument("--json", action="store_true", default=default,
                       help="write one JSON document to stdout (logs stay on stderr)")


def _module_name(command: str) -> str:
    return f"{__name__}.{command.replace('-', '_')}_cmd"


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="usdskin-wrinkles",
        description="Static and dynamic skin wrinkles for OpenUSD meshes "
        "(Wu, Kalra & Magnenat Thalmann 1996).",
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    add_global_flags(parser, suppress=False)
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    sub.required = True
    for name in SUBCOMMANDS:
        try:
            module = importlib.import_module(_module_name(name))
        except ModuleNotFoundError as exc:  # subcommand not built yet
            if exc.name == _module_name(name):
                continue
            raise
        module.register(sub)
    for subparser in sub.choices.values():
        add_global_flags(subparser, suppress=True)
    return parser


class _PrefixFormatter(logging.Formatter):
    """``INFO: message`` for farm logs."""

    def format(self, record: logging.LogRecord) -> str:
        return f"{record.levelname}: {super().format(record)}"


def configure_logging(quiet: bool = False, verbose: bool = False,
                      stream=None) -> None:
    """Log to stderr: plain messages on a terminal, level-prefixed lines when piped."""
    stream = stream if stream is not None else sys.stderr
    level = logging.ERROR if quiet else (logging.DEBUG if verbose else logging.INFO)
    handler = logging.StreamHandler(stream)
    tty = bool(getattr(stream, "isatty", lambda: False)())
    handler.setFormatter(logging.Formatter("%(message)s") if tty
                         else _PrefixFormatter("%(message)s"))
    root = logging.getLogger("usdskin_wrinkles")
    root.handlers[:] = [handler]
    root.setLevel(level)
    root.propagate = False


def normalize_argv(argv: Sequence[str]) -> list[str]:
    """Join a value that starts with ``-`` to its option: ``--points -3,7,1`` →
    ``--points=-3,7,1`` (argparse would read ``-3,7,1`` as an option). Only for
    :data:`VALUE_OPTIONS` and only when the value looks like a number."""
    out: list[str] = []
    args = list(argv)
    i = 0
    while i < len(args):
        tok = args[i]
        if tok == "--":
            out += args[i:]
            break
        nxt = args[i + 1] if i + 1 < len(args) else None
        if tok in VALUE_OPTIONS and nxt is not None and len(nxt) > 1 and nxt[0] == "-" \
                and (nxt[1].isdigit() or nxt[1] == "."):
            out.append(f"{tok}={nxt}")
            i += 2
            continue
        out.append(tok)
        i += 1
    return out


def _interrupt(signum, frame):  # noqa: ARG001
    raise Interrupted(signum)


#: what each subcommand loads, imported with signals deferred ("usd": pxr and our schema
#: plugin; "numeric": numpy and OpenImageIO). inspect, validate and apply never load the
#: numeric stack (fast start, issue 12).
_HEAVY = {"apply": ("usd",), "inspect": ("usd",), "validate": ("usd",), "micro": ("numeric",),
          "process": ("usd", "numeric"), "simulate": ("usd", "numeric")}
def _heavy_imports(command: str) -> None:
    kinds = _HEAVY.get(command, ())
    if "numeric" in kinds:
        import numpy  # noqa: F401
        import OpenImageIO  # noqa: F401
    if "usd" in kinds:
        # first: it checks the host's pxr (PxrUnavailable: one line) and registers the
        # schema plugin
        import usdskin_wrinkles.usd  # noqa: F401, I001
        from pxr import Gf, Sdf, Tf, Usd, UsdGeom, UsdShade, UsdSkel, UsdUtils, Vt  # noqa: F401


def main(argv: Sequence[str] | None = None) -> int:
    # SIGINT and SIGTERM raise Interrupted from the start: every temporary file is
    # removed by the code that made it, and the run ends with one line and status
    # 128 + signal (issue 11, item 2). While pxr, numpy and OpenImageIO are imported,
    # signals are deferred (core.signals): an exception raised inside a boost.python
    # module's initialisation leaves it half registered and the import goes on as if
    # nothing happened (seen: an interrupted run that exited 0); a signal that arrived
    # meanwhile is raised right after the imports.
    in_main = threading.current_thread() is threading.main_thread()
    old = {}
    if in_main:
        for sig in (signal.SIGINT, signal.SIGTERM):
            old[sig] = signal.signal(sig, _interrupt)
    try:
        with _library_output(argv):
            return _main(argv)
    except Interrupted as exc:  # outside the subcommand (parsing, logging set-up)
        print("usdskin-wrinkles: interrupted", file=sys.stderr)
        raw = list(sys.argv[1:] if argv is None else argv)
        if "--json" in raw:  # the one document a --json caller always gets
            from usdskin_wrinkles.cli import output

            output.emit_failure(_command_of(raw), "interrupted", exc.exit_code)
        return exc.exit_code
    except KeyboardInterrupt:
        print("usdskin-wrinkles: interrupted", file=sys.stderr)
        return 130
    finally:
        for sig, handler in old.items():
            if argv is None:
                # the program is done (its status decided): a signal during the
                # interpreter's teardown must not turn it into a death by signal
                signal.signal(sig, signal.SIG_IGN)
            else:  # called in process (tests, scripts): give the handlers back
                signal.signal(sig, handler if handler is not None else signal.SIG_DFL)


#: commands whose native (C++) stderr is captured: ``render`` relays its worker's own
#: lines, so its stderr is left as it is
_NATIVE_QUIET = frozenset(SUBCOMMANDS) - {"render"}


@contextlib.contextmanager
def _library_output(argv: Sequence[str] | None):
    """Quiet stderr (issue 24): nothing but our own lines.

    - Python warnings (numpy's overflow ``RuntimeWarning`` before our own check names
      the real problem, ...) become one log line each: DEBUG for ``RuntimeWarning``
      (our message already says it), WARNING for the others;
    - what native code writes to file descriptor 2 (USD's Tf diagnostics: "Warning: in
      _ReportErrors ... Could not open asset", path warnings) goes to a temporary file
      and comes back as DEBUG lines (``-v`` shows them). Only where ``sys.stderr`` is
      the process's own fd 2 (not under a capturing test harness), and not for
      ``render``.
    """
    import warnings

    raw = list(sys.argv[1:] if argv is None else argv)
    old_show = warnings.showwarning

    def show(message, category, filename, lineno, file=None, line=None):  # noqa: ARG001
        text = (str(message).strip().splitlines() or [category.__name__])[0]
        level = logging.DEBUG if issubclass(category, RuntimeWarning) else logging.WARNING
        log.log(level, "%s: %s", category.__name__, text)

    warnings.showwarning = show
    native = None
    if _command_of(raw) in _NATIVE_QUIET:
        native = _NativeStderr.start()
    try:
        yield
    finally:
        warnings.showwarning = old_show
        if native is not None:
            native.stop()


class _NativeStderr:
    """fd 2 pointed at a temporary file while ``sys.stderr`` writes to a duplicate of the
    real stderr (see :func:`_library_output`)."""

    def __init__(self, saved: int, tmp, old) -> None:
        self.saved, self.tmp, self.old = saved, tmp, old

    @classmethod
    def start(cls) -> _NativeStderr | None:
        import tempfile

        old = sys.stderr
        try:
            if old is not sys.__stderr__ or old.fileno() != 2:
                return None
            old.flush()
            saved = os.dup(2)
            tmp = tempfile.TemporaryFile()
            os.dup2(tmp.fileno(), 2)
        except (OSError, ValueError, AttributeError):
            return None
        sys.stderr = open(saved, "w", buffering=1, encoding=old.encoding or "utf-8",  # noqa: SIM115
                          errors="backslashreplace", closefd=False)
        return cls(saved, tmp, old)

    def stop(self) -> None:
        ours = sys.stderr
        try:
            ours.flush()
            os.dup2(self.saved, 2)
        except (OSError, ValueError):
            pass
        sys.stderr = self.old
        for h in logging.getLogger("usdskin_wrinkles").handlers:
            if getattr(h, "stream", None) is ours:
                h.setStream(self.old)
        try:
            self.tmp.seek(0)
            text = self.tmp.read(1 << 20).decode("utf-8", "backslashreplace")
        except OSError:
            text = ""
        finally:
            self.tmp.close()
        for line in text.splitlines():
            if line.strip():
                log.debug("native: %s", line.strip())
        try:
            ours.close()
            os.close(self.saved)
        except OSError:
            pass


def _main(argv: Sequence[str] | None) -> int:
    from usdskin_wrinkles.cli import output

    raw = list(sys.argv[1:] if argv is None else argv)
    wants_json = "--json" in raw[: raw.index("--")] if "--" in raw else "--json" in raw
    parser = build_parser()
    try:
        args = parser.parse_args(normalize_argv(raw))
        if args.quiet and args.verbose:
            raise UsageError("give -q or -v, not both")
    except _ArgumentError as exc:
        exc.parser.print_usage(sys.stderr)
        message = f"{exc.parser.prog}: error: {exc}"
        print(message, file=sys.stderr)
        if wants_json:
            output.emit_failure(_command_of(raw), message, 2)
        return 2
    except UsageError as exc:
        print(f"usdskin-wrinkles: error: {exc}", file=sys.stderr)
        if wants_json:
            output.emit_failure(_command_of(raw), str(exc), exc.exit_code)
        return exc.exit_code
    configure_logging(args.quiet, args.verbose)
    try:
        with signals_deferred():
            _heavy_imports(args.command)
        result = args.func(args)
    except WrinkleError as exc:
        print(f"usdskin-wrinkles: error: {exc}", file=sys.stderr)
        if args.json:
            output.emit_failure(args.command, str(exc), exc.exit_code)
        return exc.exit_code
    except PxrUnavailable as exc:  # no pxr, or one older than 24.8: the one line
        print(f"usdskin-wrinkles: error: {exc}", file=sys.stderr)
        if args.json:
            output.emit_failure(args.command, str(exc), 1)
        return 1
    except Interrupted as exc:
        print("usdskin-wrinkles: interrupted", file=sys.stderr)
        if args.json:
            output.emit_failure(args.command, "interrupted", exc.exit_code)
        return exc.exit_code
    except KeyboardInterrupt:
        print("usdskin-wrinkles: interrupted", file=sys.stderr)
        if args.json:
            output.emit_failure(args.command, "interrupted", 130)
        return 130
    except BrokenPipeError:
        # stdout closed early (e.g. `inspect STAGE | head`): exit quietly like a Unix tool
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        return 141
    except Exception as exc:  # noqa: BLE001
        # a signal that arrives while C++ runs our Python (a UsdValidation validator, a
        # Tf notice) comes back wrapped in another exception: still an interruption
        cause = _interruption(exc)
        if cause is None:
            raise
        print("usdskin-wrinkles: interrupted", file=sys.stderr)
        if args.json:
            output.emit_failure(args.command, "interrupted", cause.exit_code)
        return cause.exit_code
    return int(result or 0)


def _interruption(exc: BaseException) -> Interrupted | None:
    """The :class:`Interrupted` in the cause/context chain of ``exc``, if any."""
    seen: set[int] = set()
    cur: BaseException | None = exc
    while cur is not None and id(cur) not in seen:
        if isinstance(cur, Interrupted):
            return cur
        seen.add(id(cur))
        cur = cur.__cause__ or cur.__context__
    return None


def _command_of(raw: Sequence[str]) -> str | None:
    return next((a for a in raw if a in SUBCOMMANDS), None)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
