"""The options of ``process``, declared once (issue 20): :class:`ProcessOptions`.

Each field of the frozen dataclass carries, in its metadata, everything the rest of the
package needs to know about that option:

- ``flag``: the command-line flag (``None``: Python API only), with ``arg``: the extra
  ``argparse`` keywords (``type``, ``metavar``, ``action``...) and ``cli``: how the
  parsed value becomes the option's value (``--jobs`` default: the usable cores);
- ``help`` and ``choices``: the flag's help text and accepted values;
- ``check``: ``value -> value``, raising one line (``TypeError`` for a wrong Python
  type, :class:`WrinkleError` for a bad value) and returning the normalized value;
- ``bytes``: the textures and the strain results depend on it, so the farm records'
  key (:func:`.records.run_key`) hashes it (:meth:`ProcessOptions.key_items`);
- ``usage``: a bad value on the command line is a usage error (exit status 2, like
  argparse's own); the others exit 1 (docs/cli.md).

``cli/process_cmd.py`` builds its parser from this table (:func:`add_arguments`,
:func:`from_namespace`), ``process_stage(..., **kwargs)`` builds the object from its
keywords (:meth:`ProcessOptions.from_kwargs`), and :func:`validate` is the one check
of every option. A new option is one field here (and its use). Importing this module
imports neither numpy nor pxr (the CLI builds its parser from it).
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import numbers
import os
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

from usdskin_wrinkles.core.errors import WrinkleError

#: ``--displacement`` default: Storm applies displacement per vertex of the coarse
#: mesh, which costs far more than the normal map and shows nothing the normal map
#: does not (docs/processor.md, "Displacement"; benchmarks/storm_preview.py).
DEFAULT_DISPLACEMENT = "none"

__all__ = ["ProcessOptions", "OutputOptions", "DEFAULT_DISPLACEMENT", "FRAMES_HELP", "validate",
           "is_usage",
           "add_arguments", "from_namespace", "default_jobs"]

FRAMES_HELP = ("frames to bake: A:B[:STEP] or a farm list (1001-1050, 1-100x2, 1,5,9, "
               "1-10,20); default: the stage's animated range ('all')")


@dataclass(frozen=True)
class OutputOptions:
    """What the outputs look like (issue 14): texture encoding, displacement, masks.

    Attributes:
        texfmt: ``core.texformat.TextureFormat`` (format, mipmaps, normal convention).
        displacement: ``"none"`` or ``"height"`` (material displacement + bound).
        masks: per-frame RGBA engine masks (:mod:`.masks`).
        material: ``"preview"``, ``"materialx"`` or ``"both"`` (``usd.materialx``).
    """

    texfmt: object
    displacement: str = DEFAULT_DISPLACEMENT
    masks: bool = False
    material: str = "preview"
    #: the guide curves: ``"output"`` (in the output layer), ``"layer"`` (a layer of
    #: their own that the output sublayers) or ``"none"`` (omitted)
    guides: str = "output"


def default_jobs() -> int:
    """The number of cores this process may run on (``os.sched_getaffinity``)."""
    try:
        return max(1, len(os.sched_getaffinity(0)))
    except (AttributeError, OSError):  # pragma: no cover - not Linux
        return max(1, os.cpu_count() or 1)


def _is_int(v) -> bool:
    return isinstance(v, numbers.Integral) and not isinstance(v, bool)


# --------------------------------------------------------------------------- checks
# each ``value -> value`` (normalized); one line on a bad value


def _path_or_none(name: str) -> Callable[[Any], Any]:
    def check(v):
        if v is not None and not isinstance(v, str | os.PathLike):
            raise TypeError(f"process_stage: {name} must be a path (str or os.PathLike), "
                            f"got {type(v).__name__}")
        return v
    return check


def _bool(name: str) -> Callable[[Any], Any]:
    def check(v):
        import numpy as np

        if not isinstance(v, bool | np.bool_):
            raise TypeError(f"process_stage: {name} must be a bool, got {v!r}")
        return v
    return check


def _check_jobs(v):
    if not _is_int(v):
        raise TypeError(f"process_stage: jobs must be an int, got {type(v).__name__}")
    if v < 1:
        raise WrinkleError(f"jobs must be >= 1 worker process, got {v}")
    return v


def _check_smooth(v):
    if not _is_int(v):
        raise TypeError(f"process_stage: smooth must be an int (frames), "
                        f"got {type(v).__name__}")
    if v < 0:
        raise WrinkleError(f"--smooth must be >= 0 frames, got {v}")
    return v


def _check_smooth_radius(v):
    if not (isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)
            and v >= 0):
        raise WrinkleError(f"--smooth-radius must be >= 0 scene units, got {v}")
    return float(v)


def _check_resolution(v):
    if v is None:
        return None
    if not isinstance(v, numbers.Real) or isinstance(v, bool):
        raise TypeError(f"process_stage: resolution must be an int (texels per tile "
                        f"side) or None, got {v!r}")
    from usdskin_wrinkles.usd.params import override_problem

    why = override_problem("SkinWrinklesAPI", "resolution", v)
    if why:  # the schema's limit of skinWrinkles:resolution, which it overrides
        raise WrinkleError(why, attr="--resolution")
    return v


def _check_fmt(v):
    if not isinstance(v, str):
        raise TypeError(f"process_stage: fmt must be 'exr', 'png' or 'png8', got {v!r}")
    if v not in ("exr", "png", "png8"):
        raise WrinkleError(f"must be 'exr', 'png' or 'png8', got {v!r}", attr="fmt")
    return v


def _choice(flag: str, choices: Sequence[str]) -> Callable[[Any], Any]:
    def check(v):
        if v not in choices:
            listed = ", ".join(choices[:-1]) + f" or {choices[-1]}"
            raise WrinkleError(f"{flag} must be {listed}, got {v!r}")
        return v
    return check


def _check_material(v):
    _choice("--material", ("preview", "materialx", "both"))(v)
    if v != "preview":
        from usdskin_wrinkles.usd.materialx import require_materialx

        require_materialx()
    return v


def _check_mipmap(v):
    if v not in (False, True, "tx"):
        raise WrinkleError(f"--mipmap must be False, True or 'tx', got {v!r}")
    return v


def _check_frames(frames):
    from usdskin_wrinkles.pipeline.frames import MAX_FRAMES, parse_frame_list

    if isinstance(frames, list):  # explicit time codes (a parsed farm frame list)
        if not frames or not all(isinstance(x, numbers.Real) and not isinstance(x, bool)
                                 and math.isfinite(x) for x in frames):
            raise WrinkleError(f"a list of frames must hold finite numbers, got {frames!r}",
                               attr="frames")
        if len(frames) > MAX_FRAMES:
            raise WrinkleError(f"{len(frames)} frames in one run is more than {MAX_FRAMES}",
                               attr="frames")
    elif frames is not None and not isinstance(frames, str):
        if (not isinstance(frames, Sequence) or len(frames) != 3
                or not all(isinstance(x, numbers.Real) and not isinstance(x, bool)
                           for x in frames)):
            raise WrinkleError(f"expected a string 'A:B[:STEP]' or a tuple (A, B, STEP) of "
                               f"numbers, got {frames!r}", attr="frames")
        a, b, step = (float(x) for x in frames)
        if not (math.isfinite(a) and math.isfinite(b) and math.isfinite(step)
                and step > 0 and b >= a):
            raise WrinkleError(f"need A <= B and STEP > 0, got {tuple(frames)!r}",
                               attr="frames")
    if isinstance(frames, str):  # every accepted form, one line on a bad one
        parse_frame_list(frames)
    if isinstance(frames, tuple):
        rng = tuple(map(float, frames))
        n = math.floor((rng[1] - rng[0]) / rng[2] + 1e-9) + 1
        if n > MAX_FRAMES:  # before a list of that many frames is built
            raise WrinkleError(f"{n} frames in one run is more than {MAX_FRAMES}: "
                               "split the range into farm chunks", attr="frames")
    return frames


def _check_prims(prims):
    if prims is None:
        return None
    if isinstance(prims, str | bytes | os.PathLike):
        raise TypeError("process_stage: prims must be a list of prim paths, got a single "
                        f"{type(prims).__name__} {prims!r} (use [{str(prims)!r}])")
    try:
        items = list(prims)
    except TypeError:
        raise TypeError(f"process_stage: prims must be a list of prim paths, "
                        f"got {type(prims).__name__}") from None
    out: list[str] = []
    for p in items:
        if not isinstance(p, str) and type(p).__name__ != "Path":  # Sdf.Path
            raise TypeError(f"process_stage: prims must hold prim path strings, "
                            f"got {type(p).__name__} {p!r}")
        s = str(p)
        if s in out:
            raise WrinkleError("--prim names this mesh twice", prim=s)
        out.append(s)
    return out


def _check_scheduler(v):
    if v is not None:  # one line (install hint, bad address) before any work
        from usdskin_wrinkles.pipeline._dask_backend import parse_scheduler, require_dask

        parse_scheduler(v)
        require_dask()
    return v


def _check_clips(v):
    if v is not None and (isinstance(v, bool) or not isinstance(v, int) or v <= 0):
        raise WrinkleError(f"must be a number of frames >= 1, got {v!r}", attr="--clips")
    return v


def _cli_frames(v):
    from usdskin_wrinkles.pipeline.frames import parse_frame_list

    parsed = parse_frame_list(v)  # one line on a bad list, before any work
    return v if parsed is None else parsed


# --------------------------------------------------------------------------- the table


def _opt(default, *, flag: str | None = None, help: str = "",  # noqa: A002
         choices: Sequence | None = None, check: Callable | None = None,
         arg: dict | None = None, cli: Callable | None = None, bytes: bool = False,  # noqa: A002
         usage: bool = False):
    """A :class:`ProcessOptions` field and its metadata (the module docstring)."""
    return field(default=default, metadata={
        "flag": flag, "help": help, "choices": tuple(choices) if choices else None,
        "check": check, "arg": dict(arg or {}), "cli": cli, "bytes": bytes,
        "usage": usage})


@dataclass(frozen=True)
class ProcessOptions:
    """Every option of ``process`` / :func:`.process.process_stage` beside INPUT and
    OUTPUT (defaults: the Python API's). See the field metadata for the flags; the
    attributes are documented by :func:`.process.process_stage`."""

    textures_dir: Any = _opt(
        None, flag="--textures", check=_path_or_none("textures_dir"),
        arg={"metavar": "DIR"},
        help="texture folder (default: <OUTPUT stem>_textures beside OUTPUT)")
    frames: Any = _opt(None, flag="--frames", check=_check_frames, cli=_cli_frames,
                       arg={"metavar": "FRAMES"}, help=FRAMES_HELP)
    resolution: Any = _opt(
        None, usage=True, flag="--resolution", check=_check_resolution,
        arg={"type": int, "metavar": "N"},
        help="texels per tile side (default: skinWrinkles:resolution)")
    fmt: str = _opt(
        "exr", flag="--format", choices=("exr", "png", "png8"), check=_check_fmt,
        bytes=True,
        help="exr: float height, half normal; png: 16-bit; png8: 8-bit normal maps "
        "(16-bit heights). Every file is tagged raw (data, not colour)")
    mipmap: Any = _opt(
        False, usage=True, flag="--mipmap", choices=("exr", "tx"), check=_check_mipmap, bytes=True,
        arg={"nargs": "?", "const": "exr", "default": None},
        cli=lambda v: {None: False, "exr": True, "tx": "tx"}[v],
        help="tiled, mipmapped EXR through OpenImageIO make_texture (as maketx does), "
        "named .exr or, with 'tx', .tx")
    normal_convention: str = _opt(
        "opengl", flag="--normal-convention", choices=("opengl", "directx"), bytes=True,
        check=_choice("--normal-convention", ("opengl", "directx")),
        help="normal-map green: opengl (+Y = +t, default) or directx (flipped); the "
        "material undoes it, so Storm shades both the same")
    normal_encoding: str = _opt(
        "unsigned", flag="--normal-encoding", choices=("unsigned", "signed"), bytes=True,
        check=_choice("--normal-encoding", ("unsigned", "signed")),
        help="EXR normal maps: unsigned (default) n*0.5+0.5 in [0, 1] with the material's "
        "scale 2 and bias -1, as PNG (Storm, Blender and MaterialX all decode it); "
        "signed: [-1, 1] half floats (Blender misreads them)")
    guides: str = _opt(
        "output", flag="--guides", choices=("output", "layer", "none"),
        check=_choice("--guides", ("output", "layer", "none")),
        help="the guide BasisCurves: in the output (default), in a layer of their own "
        "that the output sublayers (<stem>.guides.usdc), or none (what the ARKit "
        "compliance rules accept)")
    displacement: str = _opt(
        DEFAULT_DISPLACEMENT, flag="--displacement", choices=("none", "height"),
        check=_choice("--displacement", ("none", "height")),
        help="none (default): the normal map alone shows the wrinkles; height: connect "
        "the height map to the material's displacement and author the displacement "
        "bound for Karma, RenderMan and Arnold")
    material: str = _opt(
        "preview", flag="--material", choices=("preview", "materialx", "both"),
        check=_check_material,
        help="the wrinkle network: UsdPreviewSurface (default), MaterialX (ND_* nodes, "
        "outputs:mtlx:surface) instead, or both. materialx and both need the MaterialX "
        "standard library (the materialx package): pip install "
        "'usdskin-wrinkles[materialx]'")
    masks: bool = _opt(
        False, flag="--masks", check=bool, bytes=True, arg={"action": "store_true"},
        help="also write per-frame RGBA engine masks (4 curves per image: band weight x "
        "activation)")
    prims: Any = _opt(
        None, flag="--prim", check=_check_prims, arg={"action": "append", "metavar": "PATH"},
        help="process this mesh (repeatable); default every SkinWrinklesAPI mesh")
    jobs: int = _opt(
        1, usage=True, flag="--jobs", check=_check_jobs, arg={"type": int, "default": None,
                                                    "metavar": "N"},
        cli=lambda v: default_jobs() if v is None else v,
        help="worker processes for the texture pass (bytes identical for any N; default: "
        "the usable cores, os.sched_getaffinity)")
    smooth_radius: float = _opt(
        0.0, flag="--smooth-radius", check=_check_smooth_radius, bytes=True,
        arg={"type": float, "metavar": "R"},
        help="area-weighted spatial average of the strain across each wrinkle over a "
        "disc of radius R on the rest surface, scene units (0: off)")
    smooth: int = _opt(
        0, usage=True, flag="--smooth", check=_check_smooth, bytes=True,
        arg={"type": int, "metavar": "FRAMES"},
        help="centred moving average of curve heights over FRAMES (0: off)")
    write_layer: bool = _opt(
        True, flag="--no-layer", check=_bool("write_layer"), arg={"action": "store_false"},
        help="farm chunk: write the textures only (no OUTPUT layer)")
    reuse_textures: bool = _opt(
        False, flag="--reuse-textures", check=_bool("reuse_textures"),
        arg={"action": "store_true"},
        help="skip frames whose textures exist (final merge of farm chunks)")
    force: bool = _opt(
        False, flag="--force", check=_bool("force"), arg={"action": "store_true"},
        help="overwrite an existing OUTPUT, data layer or texture that usdskin-wrinkles "
        "did not write (refused otherwise)")
    scheduler: Any = _opt(
        None, flag="--scheduler", check=_check_scheduler, arg={"metavar": "ADDRESS"},
        help="run the strain pass and the bake as Dask tasks: tcp://HOST:PORT of a "
        "running dask scheduler, its scheduler file (*.json), or local:N for N local "
        "worker processes (needs pip install 'usdskin-wrinkles[dask]'; workers share "
        "the filesystem)")
    clips: Any = _opt(
        None, usage=True, flag="--clips", check=_check_clips, arg={"type": int, "metavar": "CHUNK"},
        help="long shots: write the time samples as value clips of CHUNK frames each "
        "(<stem>.clips/), assembled by the data layer (OUTPUT .usda)")
    validate: bool = _opt(True, flag="--no-validate", arg={"action": "store_false"},
                          help="skip UsdValidation of the output")
    quiet: bool = _opt(True)  # the CLI's global -q/-v decide (cli/__init__.py)

    @classmethod
    def from_kwargs(cls, options: ProcessOptions | None = None,
                    **kwargs) -> ProcessOptions:
        """``options`` (default: the defaults) with ``kwargs`` replaced; an unknown
        keyword is a ``TypeError`` naming it, as a Python function's would be."""
        names = {f.name for f in dataclasses.fields(cls)}
        for k in kwargs:
            if k not in names:
                raise TypeError(f"process_stage() got an unexpected keyword argument {k!r}")
        if options is None:
            return cls(**kwargs)
        if not isinstance(options, cls):
            raise TypeError(f"process_stage: options must be a ProcessOptions, "
                            f"got {type(options).__name__}")
        return dataclasses.replace(options, **kwargs)

    def checked(self) -> ProcessOptions:
        """:func:`validate` (a method cannot be named so: ``validate`` is an option):
        every field's ``check`` in declaration order, then the checks between
        fields; returns the normalized options (``prims`` a list of path strings,
        ``smooth_radius`` a float). Nothing is read or written."""
        values = {}
        for f in dataclasses.fields(self):
            v = getattr(self, f.name)
            check = f.metadata.get("check")
            try:
                values[f.name] = check(v) if check is not None else v
            except WrinkleError as exc:
                exc.option = f.name  # which option (the CLI's exit status: usage)
                raise
        out = dataclasses.replace(self, **values)
        try:
            out.output_options()  # the texture encoding (e.g. --mipmap needs exr)
        except WrinkleError as exc:
            exc.option = "mipmap" if self.mipmap else "normal_encoding"
            raise
        if out.clips is not None and out.guides == "layer":
            exc = WrinkleError("--guides layer cannot be combined with --clips (the clips "
                               "hold every time sample)")
            exc.option = "guides"
            raise exc
        return out

    def output_options(self):
        """The :class:`.outputs.OutputOptions` of these options (one line on a bad
        combination)."""
        from usdskin_wrinkles.core.texformat import TextureFormat

        try:
            tf = TextureFormat(kind=str(self.fmt), mipmap=bool(self.mipmap),
                               tx=self.mipmap == "tx",
                               normal_convention=self.normal_convention,
                               normal_encoding=self.normal_encoding)
        except ValueError as exc:
            raise WrinkleError(str(exc)) from None
        return OutputOptions(texfmt=tf, displacement=self.displacement,
                             masks=bool(self.masks), material=self.material,
                             guides=self.guides)

    def key_items(self) -> str:
        """The canonical text of the options the textures and strain results depend on
        (fields with ``bytes``): sorted JSON, floats by ``repr``."""
        items = {}
        for f in dataclasses.fields(self):
            if f.metadata.get("bytes"):
                v = getattr(self, f.name)
                items[f.name] = repr(float(v)) if isinstance(v, float) else v
        return json.dumps(items, sort_keys=True, default=repr)


def validate(options: ProcessOptions) -> ProcessOptions:
    """The one check of every option (:meth:`ProcessOptions.checked`): one line
    (``TypeError`` for a wrong Python type, :class:`WrinkleError` for a bad value)
    naming the option; returns the normalized options."""
    return options.checked()


def is_usage(exc: WrinkleError) -> bool:
    """Whether :func:`validate` raised ``exc`` for an option declared ``usage``."""
    name = getattr(exc, "option", None)
    fields = {f.name: f for f in dataclasses.fields(ProcessOptions)}
    return name in fields and bool(fields[name].metadata.get("usage"))


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """One ``add_argument`` per field with a ``flag`` (dest: the field name)."""
    for f in dataclasses.fields(ProcessOptions):
        md = f.metadata
        if md.get("flag") is None:
            continue
        kw = {"dest": f.name, "help": md["help"]}
        if md.get("choices"):  # checked by validate(): one line, not argparse's usage block
            kw["metavar"] = "{" + ",".join(md["choices"]) + "}"
        kw.update(md.get("arg", {}))
        action = kw.get("action")
        if "default" not in kw and action not in ("store_true", "store_false"):
            kw["default"] = f.default
        parser.add_argument(md["flag"], **kw)


def from_namespace(args: argparse.Namespace, **extra) -> ProcessOptions:
    """The options of a parsed command line (each field's ``cli`` conversion), with
    ``extra`` fields (e.g. ``quiet``)."""
    values = {}
    for f in dataclasses.fields(ProcessOptions):
        if f.metadata.get("flag") is None:
            continue
        v = getattr(args, f.name)
        conv = f.metadata.get("cli")
        values[f.name] = conv(v) if conv is not None else v
    values.update(extra)
    return ProcessOptions(**values)
