"""The options of ``process``, declared once (issue 20): ``pipeline.options``.

One table drives the CLI's parser, the one validation and the farm records' key. The
proof: a dummy option added to the table in a temporary copy of the package appears in
``process --help``, is parsed, is checked (one line, exit 2) and changes the record key,
with no other file edited.
"""

from __future__ import annotations

import dataclasses
import os
import shutil
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

import usdskin_wrinkles
from usdskin_wrinkles.cli import build_parser
from usdskin_wrinkles.core.errors import WrinkleError
from usdskin_wrinkles.pipeline.options import ProcessOptions, from_namespace, validate

PKG = Path(usdskin_wrinkles.__file__).resolve().parent

DUMMY = '''
    dummy_option: int = _opt(
        0, flag="--dummy-option", bytes=True, usage=True, arg={"type": int, "metavar": "K"},
        check=lambda v: v if v >= 0 else (_ for _ in ()).throw(
            WrinkleError(f"--dummy-option must be >= 0, got {v}")),
        help="a dummy option of the table test")
'''

PROBE = textwrap.dedent('''
    import json, sys
    from pathlib import Path
    from pxr import Usd
    from usdskin_wrinkles.cli import build_parser, main
    from usdskin_wrinkles.core.errors import WrinkleError
    from usdskin_wrinkles.pipeline.options import ProcessOptions, from_namespace, validate
    from usdskin_wrinkles.pipeline._records import run_key

    src = Path(sys.argv[1])
    out = {}
    parser = build_parser()
    out["help"] = "--dummy-option" in parser._subparsers._group_actions[0].choices[
        "process"].format_help()
    args = parser.parse_args(["process", str(src), "-o", "o.usda", "--dummy-option", "3"])
    out["parsed"] = from_namespace(args).dummy_option
    out["api"] = ProcessOptions.from_kwargs(dummy_option=4).dummy_option
    try:
        validate(ProcessOptions(dummy_option=-1))
        out["refused"] = None
    except WrinkleError as exc:
        out["refused"] = str(exc)
    out["rc"] = main(["process", str(src), "-o", str(src.with_name("o.usda")),
                      "--dummy-option", "-2"])
    out["written"] = src.with_name("o.usda").exists()
    stage = Usd.Stage.Open(str(src))
    keys = [run_key(stage, [], validate(ProcessOptions(dummy_option=k))) for k in (0, 0, 5)]
    out["keys"] = keys
    print(json.dumps(out))
''')


def _copy_with_dummy(tmp_path: Path) -> Path:
    """The package copied under ``tmp_path/pkg`` with the dummy option in its table."""
    root = tmp_path / "pkg"
    shutil.copytree(PKG, root / "usdskin_wrinkles",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    opts = root / "usdskin_wrinkles" / "pipeline" / "options.py"
    text = opts.read_text(encoding="utf-8")
    anchor = "    quiet: bool = _opt(True)"
    assert text.count(anchor) == 1
    opts.write_text(text.replace(anchor, DUMMY.lstrip("\n") + anchor), encoding="utf-8")
    return root


def test_a_dummy_option_in_the_table_reaches_argparse_validation_and_the_key(tmp_path):
    import json

    root = _copy_with_dummy(tmp_path)
    src = tmp_path / "in.usda"
    src.write_text('#usda 1.0\ndef Xform "World" {}\n', encoding="utf-8")
    env = dict(os.environ, PYTHONPATH=str(root))
    proc = subprocess.run([sys.executable, "-c", PROBE, str(src)], env=env,
                          capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    got = json.loads(proc.stdout.strip().splitlines()[-1])
    assert got["help"] is True  # in process --help
    assert got["parsed"] == 3 and got["api"] == 4  # argparse and process_stage(**kw)
    assert got["refused"] == "--dummy-option must be >= 0, got -1"  # validate()
    assert got["rc"] == 2 and not got["written"]  # the CLI: a usage error, nothing written
    assert "--dummy-option must be >= 0, got -2" in proc.stderr
    k0, k0_again, k5 = got["keys"]
    assert k0 == k0_again and k0 != k5  # the record key hashes the option (bytes=True)


def test_the_copy_is_the_package_the_subprocess_imports(tmp_path):
    """Control of the test above: without the edit the flag is unknown there."""
    root = tmp_path / "pkg"
    shutil.copytree(PKG, root / "usdskin_wrinkles",
                    ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    env = dict(os.environ, PYTHONPATH=str(root))
    code = ("import usdskin_wrinkles, sys; from usdskin_wrinkles.pipeline import options; "
            "print(usdskin_wrinkles.__file__); "
            "print(hasattr(options.ProcessOptions, 'dummy_option'))")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    where, has = proc.stdout.split()
    assert Path(where).resolve().is_relative_to(root.resolve())
    assert has == "False"


def test_every_flag_of_the_table_is_a_process_flag_and_nothing_else_is():
    sub = build_parser()._subparsers._group_actions[0].choices["process"]
    flags = {s for a in sub._actions for s in a.option_strings}
    table = {f.metadata["flag"] for f in dataclasses.fields(ProcessOptions)
             if f.metadata.get("flag")}
    assert table <= flags
    # beside the table: OUTPUT and the flags every subcommand shares
    assert flags - table == {"-h", "--help", "-o", "--output", "--json", "-q", "--quiet",
                             "-v", "--verbose"}


def test_the_cli_defaults_are_the_api_defaults_except_jobs():
    from usdskin_wrinkles.pipeline.options import default_jobs

    sub = build_parser()._subparsers._group_actions[0].choices["process"]
    parsed = from_namespace(sub.parse_args(["in.usda"]), quiet=True)
    api = ProcessOptions()
    assert dataclasses.replace(parsed, jobs=api.jobs) == api
    assert parsed.jobs == default_jobs()


@pytest.mark.parametrize("kw, needle", [
    ({"jobs": 0}, "jobs must be >= 1"),
    ({"smooth": -1}, "--smooth must be >= 0"),
    ({"smooth_radius": float("nan")}, "--smooth-radius must be >= 0"),
    ({"displacement": "vector"}, "--displacement must be none or height"),
    ({"material": "glass"}, "--material must be preview, materialx or both"),
    ({"normal_convention": "up"}, "--normal-convention must be opengl or directx"),
    ({"fmt": "png", "mipmap": True}, "--mipmap needs --format exr"),
    ({"clips": 0}, "--clips: must be a number of frames >= 1"),
    ({"prims": ["/A", "/A"]}, "/A: --prim names this mesh twice"),
])
def test_validate_is_one_line_naming_the_option(kw, needle):
    with pytest.raises(WrinkleError) as info:
        validate(ProcessOptions(**kw))
    assert needle in str(info.value) and "\n" not in str(info.value)


def test_an_unknown_keyword_is_a_type_error_naming_it():
    with pytest.raises(TypeError, match="unexpected keyword argument 'resolutoin'"):
        ProcessOptions.from_kwargs(resolutoin=64)
    base = ProcessOptions(fmt="png")
    assert ProcessOptions.from_kwargs(base, smooth=2) == dataclasses.replace(base, smooth=2)


def test_the_key_text_holds_exactly_the_options_that_change_the_bytes():
    a = ProcessOptions()
    # what only schedules the work (or writes the layer) leaves the key alone
    same = dataclasses.replace(a, jobs=7, frames="1:5", quiet=False, force=True,
                               displacement="height", validate=False, write_layer=False)
    assert same.key_items() == a.key_items()
    for change in ({"smooth": 2}, {"smooth_radius": 0.5}, {"fmt": "png"},
                   {"mipmap": True}, {"normal_convention": "directx"}, {"masks": True}):
        assert dataclasses.replace(a, **change).key_items() != a.key_items(), change
