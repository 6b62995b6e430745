"""Render previews of a stage with real Storm (Hydra), headless, from usd-core code.

usd-core has no UsdImagingGL, so the pictures come from the pxr build bundled
in the ``bpy`` wheel, which lives in its own venv and its own process (DESIGN §6):
this module writes a job file and runs ``storm_worker.py`` under that venv's Python.

The render venv's Python is found, in this order (:func:`render_python`):

1. the ``python`` argument (``usdskin-wrinkles render --render-python PATH``);
2. ``$USDSKIN_WRINKLES_RENDER_PYTHON`` (the repo's Makefile passes its ``.venv-render``);
3. the venv this tool manages under the user cache,
   ``${XDG_CACHE_HOME:-~/.cache}/usdskin-wrinkles/render-venv``, made by
   ``usdskin-wrinkles render --setup`` (:func:`setup_render_venv`). The input stage is
never written; the worker adds its camera and light to an in-memory session
layer.

Each call also writes a manifest ``<prefix>.render.json`` beside the images
with, per image, the camera's view and projection matrices, so tests can map
world points to pixels (:func:`project_points`).
"""

from __future__ import annotations

import functools
import json
import logging
import math
import os
import subprocess
import sys
import tempfile
import threading
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from usdskin_wrinkles.core.errors import WrinkleError

log = logging.getLogger("usdskin_wrinkles.render")

#: Environment variable naming the render venv's Python.
PYTHON_ENV = "USDSKIN_WRINKLES_RENDER_PYTHON"
WORKER = Path(__file__).resolve().with_name("storm_worker.py")
PURPOSES = ("render", "proxy", "guide")
LIGHT_MODES = ("auto", "grazing", "camera", "none")
FRAMINGS = ("wrinkles", "all")
COMPLEXITY = (1.0, 2.0)
MAX_SIZE = 16384
#: What the render venv holds (the same pins as the Makefile's render-env).
RENDER_REQUIREMENTS = ("bpy==5.0.1", "numpy<2", "PyOpenGL>=3.1.7,<4")
_SETUP_HINT = f"run `usdskin-wrinkles render --setup`, or set {PYTHON_ENV} or --render-python"


def managed_venv() -> Path:
    """The render venv this tool manages: ``$XDG_CACHE_HOME/usdskin-wrinkles/render-venv``
    (``~/.cache/...`` when ``XDG_CACHE_HOME`` is unset or not absolute)."""
    cache = os.environ.get("XDG_CACHE_HOME", "")
    base = Path(cache) if cache and os.path.isabs(cache) else Path.home() / ".cache"
    return base / "usdskin-wrinkles" / "render-venv"


def render_python(python: str | os.PathLike | None = None) -> Path:
    """The render venv's interpreter: ``python`` if given, else
    ``$USDSKIN_WRINKLES_RENDER_PYTHON``, else the managed venv's ``bin/python``."""
    if python:
        return Path(python)
    value = os.environ.get(PYTHON_ENV)
    if value:
        return Path(value)
    return managed_venv() / "bin" / "python"


#: pip output lines worth relaying as setup progress (the rest is noise).
_PIP_NEWS = ("Collecting", "Downloading", "Installing", "Successfully", "Requirement already")
#: Seconds of silence from pip after which setup says it is still working.
HEARTBEAT_S = 15.0


def setup_render_venv(path: str | os.PathLike | None = None, base_python: str | None = None,
                      quiet: bool = False, requirements: Sequence[str] | None = None,
                      progress: Callable[[str], None] | None = None) -> Path:
    """Create (or complete) the render venv at ``path`` (default :func:`managed_venv`)
    with ``requirements`` (default :data:`RENDER_REQUIREMENTS`); returns its Python.
    Needs the package index (or a pip configuration that reaches one). ``base_python``:
    the interpreter to base it on (default this one; bpy 5.0 needs Python 3.11).
    ``progress``: called with one line per step (``render venv 2/3: ...``), with pip's
    ``Collecting``/``Downloading``/``Installing`` lines as they come, and every
    :data:`HEARTBEAT_S` seconds of silence (the bpy wheel is several hundred MB).

    Raises:
        WrinkleError: one line when venv or pip fail (with pip's last lines).
    """
    venv = Path(path) if path is not None else managed_venv()
    python = venv / "bin" / "python"
    base = base_python or getattr(sys, "_base_executable", None) or sys.executable
    steps = []
    if not python.is_file():
        steps.append((f"creating {venv}", [base, "-m", "venv", str(venv)]))
    wanted = RENDER_REQUIREMENTS if requirements is None else tuple(requirements)
    if wanted:
        steps.append((f"pip install {' '.join(wanted)} (the bpy wheel is several hundred MB: "
                      "minutes on a slow link)",
                      [str(python), "-m", "pip", "install", "--progress-bar", "off",
                       *(["--quiet"] if quiet else []), *wanted]))
    total = len(steps) + 1                       # + the Storm check (render --setup)
    say = progress or (lambda line: None)
    venv.parent.mkdir(parents=True, exist_ok=True)
    for i, (what, cmd) in enumerate(steps, 1):
        log.debug("render venv: %s", " ".join(cmd))
        say(f"render venv {i}/{total}: {what}")
        returncode, output = _run_reporting(cmd, venv, say, f"render venv {i}/{total}")
        if returncode != 0:
            raise WrinkleError(f"render venv {venv}: {' '.join(cmd[1:3])} failed: "
                               f"{_tail(output, 2)}")
    say(f"render venv {total}/{total}: checking headless Storm with {python}")
    _probe.cache_clear()
    return python


def _run_reporting(cmd: list[str], venv: Path, say: Callable[[str], None],
                   step: str) -> tuple[int, str]:
    """Run ``cmd``, relaying pip's progress lines to ``say`` and a heartbeat (``step:
    still working (N s)``) every :data:`HEARTBEAT_S` s of silence; returns (exit
    status, all output)."""
    import time

    try:
        proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                text=True, env=_worker_env())
    except OSError as exc:
        raise WrinkleError(f"render venv {venv}: cannot run {cmd[0]}: {exc}") from None
    lines: list[str] = []
    start = time.monotonic()
    mark = [start]                              # the last output or heartbeat
    done = threading.Event()

    def beat() -> None:
        while not done.wait(1.0):
            now = time.monotonic()
            if now - mark[0] >= HEARTBEAT_S:
                say(f"{step}: still working ({now - start:.0f} s)")
                mark[0] = now

    ticker = threading.Thread(target=beat, daemon=True)
    ticker.start()
    def on_line(line: str) -> None:
        mark[0] = time.monotonic()
        text = line.strip()
        if text.startswith(_PIP_NEWS):
            say(f"  {text}")

    try:
        _read_lines(proc, lines, on_line)
    finally:
        done.set()
        ticker.join()
    return proc.returncode, "".join(lines)


def _read_lines(proc, lines: list[str], on_line) -> None:
    """Collect ``proc``'s stdout into ``lines`` (calling ``on_line`` after each) until it
    exits; on any exception (Ctrl-C included) kill it, reap it and re-raise."""
    try:
        assert proc.stdout is not None
        for line in proc.stdout:
            lines.append(line)
            on_line(line)
        proc.wait()
    except BaseException:
        proc.kill()
        proc.wait()
        raise


def materialx_libraries() -> str | None:
    """The ``libraries`` folder of the ``MaterialX`` Python package this process can
    import (``pip install materialx``), found without importing it, or None. The
    worker uses it when the render venv has no MaterialX package of its own."""
    import importlib.util

    try:
        spec = importlib.util.find_spec("MaterialX")
    except (ImportError, ValueError):
        return None
    for root in (spec.submodule_search_locations or []) if spec else []:
        folder = Path(root) / "libraries"
        if (folder / "stdlib" / "stdlib_defs.mtlx").is_file():
            return str(folder)
    return None


def _worker_env() -> dict[str, str]:
    env = dict(os.environ)
    # The render venv must not see usd-core (or anything else) through PYTHONPATH.
    env.pop("PYTHONPATH", None)
    env.setdefault("PYOPENGL_PLATFORM", "egl")
    env.setdefault("EGL_PLATFORM", "surfaceless")
    return env


@functools.lru_cache(maxsize=4)
def _probe(python: str) -> tuple[bool, str]:
    if not Path(python).is_file():
        return False, f"render venv not found: {python} does not exist ({_SETUP_HINT})"
    try:
        proc = subprocess.run([python, str(WORKER), "--probe"], capture_output=True,
                              text=True, timeout=120, env=_worker_env())
    except (OSError, subprocess.TimeoutExpired) as exc:
        return False, f"render venv {python} cannot run the Storm probe: {exc}"
    if proc.returncode != 0:
        return False, f"headless Storm unavailable with {python}: {_tail(proc.stderr, 3)}"
    try:
        info = json.loads(proc.stdout.strip().splitlines()[-1])
    except (ValueError, IndexError):
        return False, f"Storm probe printed no report: {_tail(proc.stdout + proc.stderr, 3)}"
    return True, f"Storm {info.get('usd')} on OpenGL {info.get('gl')} ({python})"


def render_available(python: str | os.PathLike | None = None) -> tuple[bool, str]:
    """Whether headless Storm works here (with :func:`render_python` ``(python)``), and a
    one-line reason or description.

    Runs the worker's probe once per process (an EGL OpenGL 4.5 context and the
    bpy pxr import, about one second).
    """
    return _probe(str(render_python(python)))


def _tail(text: str, lines: int = 12) -> str:
    kept = [ln for ln in text.strip().splitlines()
            if ln.strip() and "mip level" not in ln and "invalid enum" not in ln]
    return " | ".join(kept[-lines:]) if kept else "(no output)"


def frame_label(t: float | None) -> str:
    """File-name label of a time code: ``0012`` for integral frames, ``0012.500``
    otherwise, ``default`` for the default time."""
    if t is None:
        return "default"
    if float(t).is_integer():
        return f"{int(t):04d}"
    return f"{t:08.3f}"


def _vector(value: Sequence[float] | None, what: str) -> list[float] | None:
    if value is None:
        return None
    vec = [float(c) for c in value]
    if len(vec) != 3 or not all(math.isfinite(c) for c in vec) or not any(vec):
        raise WrinkleError(f"{what} must be three finite numbers, not all zero: {value!r}")
    return vec


def render_stage(
    stage_path: str | os.PathLike,
    out_dir: str | os.PathLike,
    times: Sequence[float | None] | None = None,
    camera: str | None = None,
    width: int = 512,
    height: int = 512,
    light_dir: Sequence[float] | str = "auto",
    light_intensity: float = 1.0,
    camera_light: bool | None = None,
    view_dir: Sequence[float] | None = None,
    purposes: Sequence[str] = ("render",),
    complexity: float = 1.0,
    color_correction: str = "sRGB",
    prefix: str | None = None,
    timeout: float = 600.0,
    progress: Callable[[int, int], None] | None = None,
    python: str | os.PathLike | None = None,
    view: str | None = None,
    frame: str = "wrinkles",
    smooth: bool = True,
) -> list[Path]:
    """Render ``stage_path`` with Storm at each time code; return the PNG paths.

    ``view``: select that variant of every ``skinWrinklesView`` variant set (in the
    session layer): ``shaded``, ``compression`` or ``activation``.

    Parameters
    ----------
    times : time codes to render (``None`` entries: the default time). Without
        ``times``: the stage's start time code when it authors a time range,
        else the default time.
    camera : prim path of a ``UsdGeom.Camera`` on the stage. Its vertical
        aperture is set (in the session layer) to match ``width / height``,
        keeping the horizontal field of view. ``None``: a perspective camera
        framing ``frame`` (over all ``times``) from ``view_dir``.
    frame : what that camera frames: ``"wrinkles"`` (default), the wrinkled skin of
        the processed meshes at ``times`` (:func:`usdskin_wrinkles.render.framing.
        wrinkle_region`; the whole stage when nothing wrinkles); ``"all"``, the
        stage's bounds.
    smooth : shade the processed meshes with smooth normals (``catmullClark`` in the
        session layer, so the input's facets do not show); False draws them as
        authored.
    view_dir : (3,) world direction from the scene's centre towards the framing
        camera; default +Z for a Y-up stage, -Y for a Z-up one.
    light_dir : (3,) world direction *towards* one ``UsdLux.DistantLight`` added
        in the session layer; ``"auto"``: a key (upper left), a fill (lower
        right, a third of the key), a rim (behind, above), placed from
        the camera; ``"grazing"``: one light from the camera's upper left, about 30
        degrees above a surface facing the camera (harsh, shows every bump);
        ``"camera"``: only a head light at the camera; ``"none"``: the stage's own
        lights only.
    light_intensity : illuminance of that light (1: a white Lambert surface
        facing it renders at about 1 before colour correction).
    camera_light : the FrameRecorder head light; default only for ``"camera"``.
    purposes : purposes drawn besides ``default`` (render, proxy, guide).
    complexity : Storm refinement complexity, 1.0 (coarse) to 2.0.
    color_correction : ``"sRGB"`` (previews) or ``"disabled"`` (linear values).
    prefix : image name prefix, default the stage's file stem; images are
        ``<out_dir>/<prefix>.<frame>.png`` and the manifest
        ``<out_dir>/<prefix>.render.json``.
    timeout : seconds for the whole worker run.
    progress : called as ``progress(done, total)`` after each image.
    python : the render venv's interpreter (default: see :func:`render_python`).

    Raises
    ------
    WrinkleError : bad arguments, no render venv, or Storm failed (with the
        worker's stderr tail).
    """
    stage_path = Path(stage_path)
    light = _check_arguments(stage_path, out_dir, width, height, purposes, color_correction,
                             light_dir, light_intensity, complexity, timeout, frame)
    if times is None:
        times = [_default_time(stage_path)]
    times = [None if t is None else float(t) for t in times]
    if not times:
        raise WrinkleError("no times to render")
    if any(t is not None and not math.isfinite(t) for t in times):
        raise WrinkleError(f"times must be finite: {times}")
    out_dir = Path(out_dir)
    prefix = prefix or stage_path.name.split(".")[0]
    outputs = [out_dir / f"{prefix}.{frame_label(t)}.png" for t in times]
    if len(set(outputs)) != len(outputs):
        raise WrinkleError("two requested times give the same image name")
    manifest = out_dir / f"{prefix}.render.json"

    python = render_python(python)
    ok, why = render_available(python)
    if not ok:
        raise WrinkleError(why)

    region = None
    if camera is None and frame == "wrinkles":
        from usdskin_wrinkles.render.framing import wrinkle_region

        region = wrinkle_region(stage_path, times)
        if region is None:
            log.info("framing: nothing wrinkles in %s at these frames; framing the whole "
                     "stage", stage_path)
        else:
            log.info("framing the wrinkled skin of %s (%d curve(s)%s)",
                     ", ".join(region.meshes), region.curves,
                     ", where they wrinkle at any frame" if region.whole_animation else "")
    try:
        out_dir.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise WrinkleError(f"output folder {out_dir}: {exc.strerror}") from exc

    from usdskin_wrinkles import plugin_path

    job = {
        "stage": str(stage_path.resolve()),
        "outputs": [str(p.resolve()) for p in outputs],
        "times": times,
        "manifest": str(manifest.resolve()),
        "width": width,
        "height": height,
        "camera": camera,
        "view_dir": _vector(view_dir, "view direction"),
        "light_dir": light,
        "light_intensity": float(light_intensity),
        "purposes": [p for p in purposes if p != "default"],
        "complexity": float(complexity),
        "color_correction": color_correction,
        "plugin_path": plugin_path(),
        "variants": {"skinWrinklesView": view} if view else {},
        "mtlx_libraries": materialx_libraries(),
        "frame_box": None if region is None else [region.lo.tolist(), region.hi.tolist()],
        "smooth": bool(smooth),
    }
    if camera_light is not None:
        job["camera_light"] = bool(camera_light)

    with tempfile.TemporaryDirectory(prefix="usdskin-render-") as tmp:
        job_path = Path(tmp) / "job.json"
        job_path.write_text(json.dumps(job), encoding="utf-8")
        log.info("rendering %d image(s) of %s with Storm", len(times), stage_path)
        returncode, stdout, stderr = _run_worker(python, job_path, Path(tmp), timeout,
                                                 len(times), progress)
    if returncode is None:
        raise WrinkleError(f"Storm render of {stage_path} timed out after {timeout:g} s: "
                           f"{_tail(stderr, 3)}")
    if returncode == 2:                           # the worker rejected the job
        errors = [ln.split("error: ", 1)[1] for ln in stderr.splitlines()
                  if ln.startswith("storm_worker: error: ")]
        raise WrinkleError(errors[-1] if errors else f"Storm render of {stage_path}: "
                           f"{_tail(stderr)}")
    if returncode != 0:
        raise WrinkleError(f"Storm render of {stage_path} failed (exit {returncode}): "
                           f"{_tail(stderr)}")
    missing = [p for p in outputs if not p.is_file()]
    if missing:
        raise WrinkleError(f"Storm render of {stage_path} wrote no {missing[0].name}: "
                           f"{_tail(stderr)}")
    for line in stderr.splitlines():
        if "storm_worker: warning" in line:
            log.warning("%s", line)
    for line in stdout.splitlines():
        log.debug("%s", line)
    return outputs


def _check_arguments(stage_path: Path, out_dir: str | os.PathLike, width: int, height: int,
                     purposes: Sequence[str], color_correction: str,
                     light_dir: Sequence[float] | str, light_intensity: float,
                     complexity: float, timeout: float, frame: str) -> list[float] | str:
    """Every argument check that needs no worker, in one place (before the worker
    starts); returns the light (a mode or a unit-less (3,) direction).

    Raises:
        WrinkleError: one line naming the argument and what is wrong.
    """
    if not stage_path.is_file():
        what = "is a folder" if stage_path.is_dir() else "no such file"
        raise WrinkleError(f"stage {stage_path}: {what}")
    out = Path(out_dir)
    if out.exists() and not out.is_dir():
        raise WrinkleError(f"output folder {out}: exists and is not a folder (-o names the "
                           "folder the images go into)")
    if not (isinstance(width, int) and isinstance(height, int) and width > 0 and height > 0):
        raise WrinkleError(f"image size must be positive integers, got {width}x{height}")
    if width > MAX_SIZE or height > MAX_SIZE:
        raise WrinkleError(f"image size {width}x{height} is larger than {MAX_SIZE}")
    bad = [p for p in purposes if p not in (*PURPOSES, "default")]
    if bad:
        raise WrinkleError(f"unknown purpose {bad[0]!r}: choose from {', '.join(PURPOSES)}")
    if color_correction not in ("sRGB", "disabled"):
        raise WrinkleError(f"color correction {color_correction!r}: use sRGB or disabled")
    if not (isinstance(complexity, (int, float)) and COMPLEXITY[0] <= complexity <= COMPLEXITY[1]):
        raise WrinkleError(f"complexity {complexity}: must lie in [{COMPLEXITY[0]}, "
                           f"{COMPLEXITY[1]}]")
    if not (isinstance(timeout, (int, float)) and math.isfinite(timeout) and timeout > 0):
        raise WrinkleError(f"timeout {timeout}: must be a positive number of seconds")
    if frame not in FRAMINGS:
        raise WrinkleError(f"framing {frame!r}: use {' or '.join(FRAMINGS)}")
    if not (math.isfinite(light_intensity) and light_intensity >= 0):
        raise WrinkleError(f"light intensity must be >= 0, got {light_intensity}")
    if isinstance(light_dir, str):
        if light_dir not in LIGHT_MODES:
            raise WrinkleError(f"light direction {light_dir!r}: give x,y,z or one of "
                               f"{', '.join(LIGHT_MODES)}")
        return light_dir
    return _vector(light_dir, "light direction")  # type: ignore[return-value]


def _run_worker(python: Path, job_path: Path, tmp: Path, timeout: float, total: int,
                progress: Callable[[int, int], None] | None) -> tuple[int | None, str, str]:
    """Run the worker, streaming its stdout (one ``rendered`` line per image) to
    ``progress(done, total)``. Returns (exit status or None on timeout, stdout, stderr)."""
    err_path = tmp / "stderr.txt"
    lines: list[str] = []
    with open(err_path, "w+", encoding="utf-8", errors="replace") as err:
        proc = subprocess.Popen([str(python), str(WORKER), str(job_path)],
                                stdout=subprocess.PIPE, stderr=err, text=True,
                                env=_worker_env())
        fired = threading.Event()

        def _kill() -> None:
            fired.set()
            proc.kill()

        timer = threading.Timer(timeout, _kill)
        timer.start()
        def on_line(line: str) -> None:
            if progress is not None and line.startswith("rendered "):
                progress(sum(ln.startswith("rendered ") for ln in lines), total)

        try:
            _read_lines(proc, lines, on_line)
        finally:
            timer.cancel()
        timed_out = fired.is_set()
        err.seek(0)
        stderr = err.read()
    return (None if timed_out else proc.returncode), "".join(lines), stderr


def _default_time(stage_path: Path) -> float | None:
    """The stage's start time code when it authors a range, else the default time."""
    from pxr import Usd

    layer_stage = Usd.Stage.Open(str(stage_path), Usd.Stage.LoadNone)
    if layer_stage.HasAuthoredTimeCodeRange():
        return float(layer_stage.GetStartTimeCode())
    return None


# --------------------------------------------------------------------------- manifest

def read_manifest(out_dir: str | os.PathLike, prefix: str) -> dict:
    """The manifest written by :func:`render_stage` (``<prefix>.render.json``)."""
    path = Path(out_dir) / f"{prefix}.render.json"
    try:
        return json.loads(path.read_text(encoding="utf-8"))
    except OSError as exc:
        raise WrinkleError(f"render manifest {path}: {exc.strerror}") from exc


def camera_for(image: str | os.PathLike) -> dict:
    """The manifest entry (camera matrices, size, time) of one rendered image."""
    image = Path(image).resolve()
    parts = image.name.split(".")
    for i in range(len(parts) - 2, 0, -1):        # <prefix>.<frame>.png, prefix may hold dots
        prefix = ".".join(parts[:i])
        if (image.parent / f"{prefix}.render.json").is_file():
            for entry in read_manifest(image.parent, prefix)["images"]:
                if Path(entry["path"]) == image:
                    return entry
    raise WrinkleError(f"no render manifest in {image.parent} lists {image.name}")


def project_points(points: np.ndarray, camera: dict) -> tuple[np.ndarray, np.ndarray]:
    """World points to image pixels with the camera the worker rendered with.

    Parameters
    ----------
    points : (N, 3) world-space points (scene units).
    camera : a manifest entry (:func:`camera_for`): ``view``, ``projection``
        (4x4, Gf row-vector convention), ``width``, ``height``.

    Returns
    -------
    pixels : (N, 2) float64 ``(x, y)``, x right and y down from the image's
        top-left corner, in pixels (the centre of pixel ``[i, j]`` is
        ``(j + 0.5, i + 0.5)``, as in docs/architecture.md).
    depth : (N,) float64 NDC depth in [-1, 1] for points inside the clip range.
    """
    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    homo = np.concatenate([pts, np.ones((len(pts), 1))], axis=1)
    clip = homo @ np.asarray(camera["view"]) @ np.asarray(camera["projection"])
    ndc = clip[:, :3] / clip[:, 3:4]
    w, h = camera["width"], camera["height"]
    pixels = np.stack([(ndc[:, 0] + 1.0) * 0.5 * w, (1.0 - ndc[:, 1]) * 0.5 * h], axis=1)
    return pixels, ndc[:, 2]


def main(argv: Sequence[str] | None = None) -> int:  # pragma: no cover - debugging aid
    ok, why = render_available()
    print(why)
    return 0 if ok else 1


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
