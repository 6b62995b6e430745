"""A signal that arrives while C++ runs our Python (a UsdValidation validator, a Tf
notice) reaches the CLI wrapped in another exception; it is still an interruption:
one line and status 128 + signal, never a traceback (found by the random-signal test)."""

from __future__ import annotations

import signal

from usdskin_wrinkles import cli
from usdskin_wrinkles.core.errors import Interrupted


def test_an_interruption_wrapped_by_cpp_exits_like_one(monkeypatch, capsys, tmp_path):
    def wrapped(args):  # what pxr does with an exception raised in a Python callback
        try:
            raise Interrupted(signal.SIGTERM)
        except Interrupted as exc:
            raise RuntimeError("Python exception in a UsdValidation task") from exc

    parser = cli.build_parser()
    real = cli.build_parser

    def build():
        p = real()
        for action in p._subparsers._group_actions:
            action.choices["plugin-path"].set_defaults(func=wrapped)
        return p

    monkeypatch.setattr(cli, "build_parser", build)
    assert parser is not None
    rc = cli.main(["plugin-path"])
    err = capsys.readouterr().err.strip().splitlines()
    assert rc == 128 + signal.SIGTERM
    assert err == ["usdskin-wrinkles: interrupted"]


def test_other_exceptions_are_not_taken_for_interruptions():
    assert cli._interruption(RuntimeError("x")) is None
    try:
        try:
            raise ValueError("inner")
        except ValueError as inner:
            raise RuntimeError("outer") from inner
    except RuntimeError as exc:
        assert cli._interruption(exc) is None


def test_image_writes_take_signals_after_the_file_is_closed():
    """A signal inside an image write (open, write, close) is handled after the close:
    an interrupted PNG write made libpng print 'No IDATs written into file'."""
    import os

    from usdskin_wrinkles.core.signals import signals_deferred

    seen: list[str] = []

    def handler(signum, frame):  # noqa: ARG001
        seen.append("handled")

    old = signal.signal(signal.SIGTERM, handler)
    try:
        with signals_deferred():
            os.kill(os.getpid(), signal.SIGTERM)
            for _ in range(1000):  # bytecodes: a live handler would have run by now
                pass
            seen.append("closed")
        assert seen == ["closed", "handled"]
        assert signal.getsignal(signal.SIGTERM) is handler
    finally:
        signal.signal(signal.SIGTERM, old)
