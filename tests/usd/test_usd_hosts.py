"""Inside any host's own USD, from 24.8 on (issue 23, item 4).

- Where the host's UsdValidation cannot register Python validators (USD before 26.5,
  Blender 5.0's 25.08), ``validate_stage`` runs ours itself: the same issues, with the
  same messages and names, as through UsdValidation; one warning says so.
- Importing the USD layer without a pxr, or with one older than 24.8, says so in one
  line, and so does every USD subcommand.
"""

from __future__ import annotations

import logging
import os
import subprocess
import sys
from pathlib import Path

import pytest
from test_validation import BREAKERS, good_stage
from usd_markers import needs_validator_registration

import usdskin_wrinkles
from usdskin_wrinkles.usd import compat, validation

REPO = Path(usdskin_wrinkles.__file__).resolve().parent.parent


def _own_path(monkeypatch) -> None:
    """Make this process behave as a USD without Python validator registration."""
    monkeypatch.setattr(validation, "CAN_REGISTER_VALIDATORS", False)
    monkeypatch.setattr(validation, "_told", [])


@needs_validator_registration
@pytest.mark.parametrize("case", BREAKERS, ids=[b[0] for b in BREAKERS])
def test_own_path_gives_the_issues_usd_validation_gives(case, monkeypatch):
    """Every breaker of tests/test_validation.py: identical Issue lists (prim, property,
    severity, message, validator.error name) through both paths."""
    _id, mutate, *_ = case
    stage = good_stage()
    mutate(stage)
    through_usd = validation.validate_stage(stage, standard=False)
    assert any(i.is_error for i in through_usd)
    with monkeypatch.context() as m:
        _own_path(m)
        own = validation.validate_stage(stage, standard=False)
        own_prim = validation.validate_prim(stage.GetPrimAtPath("/Face"))
    assert own == through_usd
    assert own_prim == [i for i in through_usd if i.prim == "/Face"]


@needs_validator_registration
def test_own_path_keeps_the_standard_validators(monkeypatch):
    """On 25.x the stock C++ validators still run through UsdValidation beside ours."""
    stage = good_stage()
    stage.GetRootLayer().ClearDefaultPrim()
    stage.GetPrimAtPath("/Face").GetAttribute("skinWrinkles:micro:levels").Set(9)
    through_usd = validation.validate_stage(stage)
    with monkeypatch.context() as m:
        _own_path(m)
        own = validation.validate_stage(stage)
    assert {"MissingDefaultPrim", "LevelsOutOfRange"} <= {i.error_name for i in own}
    assert own == through_usd


def test_own_path_says_once_that_usd_validation_will_not_list_ours(monkeypatch, caplog):
    stage = good_stage()
    stage.GetPrimAtPath("/Face").GetAttribute("skinWrinkles:micro:levels").Set(9)
    _own_path(monkeypatch)
    with caplog.at_level(logging.WARNING, logger="usdskin_wrinkles.usd.validation"):
        first = validation.validate_stage(stage, standard=False)
        second = validation.validate_stage(stage, standard=False)
    assert first == second
    levels = [i for i in first if i.property == "skinWrinkles:micro:levels"]
    assert [(i.severity, i.message) for i in levels] == [("error", "9 is outside [1, 6]")]
    told = [r.getMessage() for r in caplog.records]
    assert len(told) == 1 and compat.version_text() in told[0], told
    assert "won't list them" in told[0] or "no UsdValidation" in told[0]


def test_register_validators_matches_the_host_api():
    assert validation.register_validators() is compat.CAN_REGISTER_VALIDATORS
    if not compat.CAN_REGISTER_VALIDATORS:
        with pytest.raises(RuntimeError, match="RegisterPrimValidator"):
            validation.our_validators()


def _python(code: str, fake_pxr: Path | None, cwd: Path) -> subprocess.CompletedProcess:
    env = {k: v for k, v in os.environ.items() if k not in ("PXR_PLUGINPATH_NAME",)}
    env["PYTHONPATH"] = os.pathsep.join(([str(fake_pxr)] if fake_pxr else []) + [str(REPO)])
    return subprocess.run([sys.executable, "-c", code], env=env, cwd=cwd,
                          capture_output=True, text=True, timeout=120)


def _old_pxr(tmp_path: Path, version: tuple[int, int]) -> Path:
    """A folder with a stand-in ``pxr`` whose Usd reports ``version`` (as USD does:
    ``(0, year, month)``)."""
    root = tmp_path / "oldpxr"
    (root / "pxr" / "Usd").mkdir(parents=True)
    (root / "pxr" / "__init__.py").write_text("")
    (root / "pxr" / "Usd" / "__init__.py").write_text(
        f"def GetVersion():\n    return (0, {version[0]}, {version[1]})\n")
    return root


def test_no_pxr_is_one_line_naming_what_is_missing(tmp_path):
    code = ("import sys; sys.modules['pxr'] = None\n"
            "import usdskin_wrinkles  # the numeric package needs no pxr\n"
            "try:\n    import usdskin_wrinkles.usd\n"
            "except usdskin_wrinkles.PxrUnavailable as exc:\n    print(exc)\n")
    proc = _python(code, None, tmp_path)
    assert proc.returncode == 0, proc.stderr
    lines = proc.stdout.strip().splitlines()
    assert len(lines) == 1, lines
    assert "pxr" in lines[0] and "24.8" in lines[0] and "usdskin-wrinkles[usd]" in lines[0]


def test_pxr_older_than_24_8_is_one_line_naming_both_versions(tmp_path):
    old = _old_pxr(tmp_path, (24, 5))
    proc = _python("import usdskin_wrinkles.usd", old, tmp_path)
    assert proc.returncode != 0
    last = proc.stderr.strip().splitlines()[-1]
    assert last.startswith("usdskin_wrinkles.PxrUnavailable: "), last
    assert "24.5" in last and "24.8 or newer" in last and str(old / "pxr") in last


@pytest.mark.parametrize("version", [(24, 5), (23, 11)])
def test_cli_refuses_an_old_pxr_in_one_line(tmp_path, version):
    old = _old_pxr(tmp_path, version)
    stage = tmp_path / "s.usda"
    stage.write_text("#usda 1.0\n")
    code = ("import sys\nfrom usdskin_wrinkles.cli import main\n"
            f"sys.exit(main(['inspect', {str(stage)!r}]))\n")
    proc = _python(code, old, tmp_path)
    assert proc.returncode == 1
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("usdskin-wrinkles: error: ")
    assert f"{version[0]}.{version[1]}" in lines[0] and "24.8" in lines[0]
