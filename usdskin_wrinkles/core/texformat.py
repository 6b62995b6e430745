"""How the processor's textures are encoded (issue 14): file format, bit depth,
mipmaps and the normal-map convention. Pure Python (no numpy, no OIIO, no pxr).

=========  ===========================  ==============================================
format     height map                   normal map
=========  ===========================  ==============================================
``exr``    float32 EXR, scene units     half EXR ``n·0.5 + 0.5`` (``signed``: [-1, 1])
``png``    16-bit PNG ``(h + A) / 2A``  16-bit PNG ``n·0.5 + 0.5``
``png8``   16-bit PNG ``(h + A) / 2A``  8-bit PNG ``n·0.5 + 0.5`` (BC5-ready)
=========  ===========================  ==============================================

``mipmap`` (EXR only) writes tiled, mipmapped OpenEXR through OpenImageIO's
``make_texture`` (what ``maketx`` does), named ``.exr`` or, with ``tx``, ``.tx``.
Every texture is data, not colour: the files carry ``oiio:ColorSpace`` "Raw"
(OpenEXR: ``colorInteropID "data"``; PNG: no sRGB/gAMA chunk and a ``ColorSpace
raw`` text chunk) and the material's ``inputs:file`` has ``colorSpace = "raw"``.

``normal_convention``: ``opengl`` (+Y = +t, green up; the project's convention,
DESIGN §6) or ``directx`` (green flipped, +Y = −t, as Unreal and DirectX engines
expect). The material undoes the flip with a negative green scale, so Storm
shades both the same.

``normal_encoding`` (EXR only; issue 23): ``unsigned`` (the default) stores
``n·0.5 + 0.5`` in [0, 1], decoded by the texture's ``scale`` 2 and ``bias`` −1 (the
PNG convention); ``signed`` stores the normal itself in [-1, 1] (no scale/bias).
Unsigned is the default because every importer decodes it: Storm and MaterialX honour
scale/bias either way, but Blender's USD importer ignores scale/bias on float files and
feeds the texture to a normal-map node that expects [0, 1] data, so it misreads
``signed`` files (docs/processor.md, "Normal-map encoding").
"""

from __future__ import annotations

from dataclasses import dataclass

__all__ = ["TextureFormat", "FORMATS", "NORMAL_CONVENTIONS", "NORMAL_ENCODINGS"]

FORMATS = ("exr", "png", "png8")
NORMAL_CONVENTIONS = ("opengl", "directx")
NORMAL_ENCODINGS = ("unsigned", "signed")


@dataclass(frozen=True)
class TextureFormat:
    """The encoding of a run's textures.

    Attributes:
        kind: ``"exr"``, ``"png"`` or ``"png8"``.
        mipmap: tiled, mipmapped EXR through ``make_texture`` (EXR only).
        tx: name mipmapped files ``.tx`` instead of ``.exr``.
        normal_convention: ``"opengl"`` or ``"directx"`` (green flipped).
        normal_encoding: ``"unsigned"`` (``n·0.5 + 0.5``) or ``"signed"`` ([-1, 1],
            EXR only).
    """

    kind: str = "exr"
    mipmap: bool = False
    tx: bool = False
    normal_convention: str = "opengl"
    normal_encoding: str = "unsigned"

    def __post_init__(self) -> None:
        if self.kind not in FORMATS:
            raise ValueError(f"--format must be one of {', '.join(FORMATS)}, got {self.kind!r}")
        if self.normal_convention not in NORMAL_CONVENTIONS:
            raise ValueError("--normal-convention must be opengl or directx, got "
                             f"{self.normal_convention!r}")
        if self.normal_encoding not in NORMAL_ENCODINGS:
            raise ValueError("--normal-encoding must be unsigned or signed, got "
                             f"{self.normal_encoding!r}")
        if self.normal_encoding == "signed" and self.kind != "exr":
            raise ValueError(f"--normal-encoding signed needs --format exr, got {self.kind!r}")
        if (self.mipmap or self.tx) and self.kind != "exr":
            raise ValueError(f"--mipmap needs --format exr, got {self.kind!r}")

    @property
    def ext(self) -> str:
        """File extension without the dot: ``exr``, ``tx`` or ``png``."""
        if self.kind == "exr":
            return "tx" if self.tx else "exr"
        return "png"

    @property
    def integer(self) -> bool:
        """Integer (PNG) files, decoded by the material's scale and bias."""
        return self.kind != "exr"

    @property
    def unsigned_normals(self) -> bool:
        """Normal maps hold ``n·0.5 + 0.5`` in [0, 1] (decoded by scale 2, bias −1)."""
        return self.integer or self.normal_encoding == "unsigned"

    @property
    def normal_bits(self) -> int:
        """Bits per channel of integer normal maps (8 for ``png8``, else 16)."""
        return 8 if self.kind == "png8" else 16

    @property
    def green_sign(self) -> float:
        """+1 (OpenGL) or −1 (DirectX): the factor on the stored green channel."""
        return -1.0 if self.normal_convention == "directx" else 1.0

    @classmethod
    def of(cls, fmt) -> TextureFormat:
        """A :class:`TextureFormat` from itself or a format name (``"exr"``...)."""
        return fmt if isinstance(fmt, TextureFormat) else cls(kind=str(fmt))
