"""Headless Storm (real Hydra) renderer, run as a script by the *render* venv.

This file is never imported by a usd-core process: it runs under the Python of
the render venv (``.venv-render``, with the ``bpy`` wheel), whose bundled pxr
build has UsdImagingGL, UsdAppUtils and ``HdStormRendererPlugin`` (DESIGN §6).
usd-core and that pxr must never share a process, so
:mod:`usdskin_wrinkles.render.storm` runs this script in a subprocess.

Usage::

    python storm_worker.py JOB.json      # render what JOB.json asks for
    python storm_worker.py --probe       # check pxr + an EGL OpenGL 4.5 context

The job (JSON object) holds::

    stage        path of the stage to render (opened read-only; never saved)
    outputs      list of PNG paths, one per entry of ``times``
    times        list of time codes (numbers) or null for the default time
    manifest     path of the JSON manifest to write (camera matrices per image)
    width, height            image size in pixels
    camera       prim path of a UsdGeom.Camera on the stage, or null for a
                 framing camera made in the session layer
    view_dir     (3,) direction from the scene's centre towards the framing
                 camera (world space); null: +Z for Y-up stages, -Y for Z-up
    light_dir    (3,) direction *towards* one UsdLux.DistantLight (world space);
                 "auto" (default): the key/fill/rim rig (:data:`RIG`);
                 "grazing": one light from the camera's upper left;
                 "camera": only FrameRecorder's head light; "none": no light
    frame_box    [lo, hi] world box for the framing camera (the wrinkled skin), or
                 null for the stage's bounds
    smooth       bool (default true): processed meshes to catmullClark (smooth normals)
    mtlx_libraries   MaterialX libraries folder to use when this venv has none
    light_intensity   illuminance of that UsdLux.DistantLight (1: a white
                 Lambert surface facing it renders at about 1)
    camera_light bool, FrameRecorder's point light at the camera (default:
                 only when light_dir is "camera")
    purposes     subset of ["render", "proxy", "guide"] (default is always drawn)
    complexity   Storm refinement complexity (1.0 = coarse, up to 2.0)
    color_correction   "disabled" (linear values) or "sRGB"
    plugin_path  folder to put on PXR_PLUGINPATH_NAME (our schema plugin)

Everything this script adds (camera, light, aperture fit) goes into the stage's
in-memory session layer; the input layers are never written.

The manifest records, per image, the view and projection matrices the camera
had (Gf row-vector convention: ``clip = [x, y, z, 1] @ view @ projection``),
so callers can project world points to pixels: ``px = (ndc_x + 1) / 2 * W``,
``py = (1 - ndc_y) / 2 * H`` (row 0 at the top of the PNG).

Exit status: 0 success, 2 bad job (one line on stderr), 3 render failure.
"""

from __future__ import annotations

import glob
import importlib.util
import json
import math
import os
import sys
import time
from types import SimpleNamespace

#: pxr modules of the bpy build, filled by :func:`import_pxr`.
P = SimpleNamespace()

CAMERA_PATH = "/UsdSkinWrinklesPreviewCamera"
LIGHT_PATH = "/UsdSkinWrinklesPreviewLight"
LIGHTS_PATH = "/UsdSkinWrinklesPreviewLights"
RENDERER = "HdStormRendererPlugin"
LIGHT_MODES = ("auto", "grazing", "camera", "none")
SUN_INTENSITY = 50000.0    # UsdLux.DistantLight fallbacks
SUN_ANGLE = 0.53


class JobError(Exception):
    """Bad job input: reported as one line, exit status 2."""


class RenderFailure(Exception):
    """Storm did not produce an image: exit status 3."""


# --------------------------------------------------------------------------- setup

def bpy_pxr_site_packages() -> str:
    """Folder of the pxr build bundled in the bpy wheel (``bpy/<ver>/python/lib/
    python3.x/site-packages``), found without importing bpy."""
    spec = importlib.util.find_spec("bpy")
    if spec is None or not spec.submodule_search_locations:
        raise JobError(f"the bpy wheel is not installed in {sys.prefix}")
    for root in spec.submodule_search_locations:
        hits = sorted(glob.glob(os.path.join(root, "*", "python", "lib", "python3*",
                                             "site-packages", "pxr", "__init__.py")))
        if hits:
            return os.path.dirname(os.path.dirname(hits[-1]))
    raise JobError(f"no pxr build found inside the bpy wheel at {spec.submodule_search_locations}")


def make_gl_context():
    """Create and make current a surfaceless EGL pbuffer context for OpenGL 4.5
    core (Mesa llvmpipe on a machine without a GPU). Returns the GL version string."""
    os.environ.setdefault("PYOPENGL_PLATFORM", "egl")
    os.environ.setdefault("EGL_PLATFORM", "surfaceless")
    import ctypes

    try:
        from OpenGL import EGL
    except Exception as exc:  # pragma: no cover - depends on the machine
        raise RenderFailure(f"PyOpenGL cannot load EGL ({exc}); install libegl1 and "
                            "libgl1-mesa-dri") from exc
    dpy = EGL.eglGetDisplay(EGL.EGL_DEFAULT_DISPLAY)
    major, minor = EGL.EGLint(), EGL.EGLint()
    if dpy == EGL.EGL_NO_DISPLAY or not EGL.eglInitialize(dpy, ctypes.pointer(major),
                                                          ctypes.pointer(minor)):
        raise RenderFailure("eglInitialize failed: no EGL display (install libegl1 and "
                            "libgl1-mesa-dri; EGL_PLATFORM=surfaceless)")
    attrs = [EGL.EGL_SURFACE_TYPE, EGL.EGL_PBUFFER_BIT,
             EGL.EGL_RED_SIZE, 8, EGL.EGL_GREEN_SIZE, 8, EGL.EGL_BLUE_SIZE, 8,
             EGL.EGL_ALPHA_SIZE, 8, EGL.EGL_DEPTH_SIZE, 24,
             EGL.EGL_RENDERABLE_TYPE, EGL.EGL_OPENGL_BIT, EGL.EGL_NONE]
    config, count = EGL.EGLConfig(), EGL.EGLint()
    if not EGL.eglChooseConfig(dpy, (EGL.EGLint * len(attrs))(*attrs), ctypes.pointer(config),
                               1, ctypes.pointer(count)) or count.value < 1:
        raise RenderFailure("eglChooseConfig found no OpenGL pbuffer config")
    surface = EGL.eglCreatePbufferSurface(
        dpy, config, (EGL.EGLint * 5)(EGL.EGL_WIDTH, 16, EGL.EGL_HEIGHT, 16, EGL.EGL_NONE))
    if not EGL.eglBindAPI(EGL.EGL_OPENGL_API):
        raise RenderFailure("eglBindAPI(EGL_OPENGL_API) failed")
    ctx_attrs = [EGL.EGL_CONTEXT_MAJOR_VERSION, 4, EGL.EGL_CONTEXT_MINOR_VERSION, 5,
                 EGL.EGL_CONTEXT_OPENGL_PROFILE_MASK, EGL.EGL_CONTEXT_OPENGL_CORE_PROFILE_BIT,
                 EGL.EGL_NONE]
    ctx = EGL.eglCreateContext(dpy, config, EGL.EGL_NO_CONTEXT,
                               (EGL.EGLint * len(ctx_attrs))(*ctx_attrs))
    if ctx == EGL.EGL_NO_CONTEXT:
        raise RenderFailure("eglCreateContext failed: OpenGL 4.5 core is not available")
    if not EGL.eglMakeCurrent(dpy, surface, surface, ctx):
        raise RenderFailure("eglMakeCurrent failed")
    from OpenGL import GL

    version = GL.glGetString(GL.GL_VERSION)
    renderer = GL.glGetString(GL.GL_RENDERER)
    return f"{version.decode()} / {renderer.decode()}"


def materialx_libraries(site: str, fallback: str | None) -> str | None:
    """The MaterialX standard libraries folder for Storm: that of the ``MaterialX``
    Python package this interpreter sees (the one bundled in bpy's site-packages, or
    one pip installed in the render venv), else ``fallback`` (the usd-core venv's
    package, from the job), else None."""
    found = []
    for root in (site, *sys.path):
        found.append(os.path.join(root, "MaterialX", "libraries"))
    spec = importlib.util.find_spec("MaterialX")
    if spec is not None and spec.submodule_search_locations:
        found.extend(os.path.join(r, "libraries") for r in spec.submodule_search_locations)
    if fallback:
        found.append(fallback)
    for folder in found:
        if os.path.isfile(os.path.join(folder, "stdlib", "stdlib_defs.mtlx")):
            return folder
    return None


def mtlx_libraries_found() -> bool:
    """Whether a folder of ``PXR_MTLX_STDLIB_SEARCH_PATHS`` holds the MaterialX
    standard library (``stdlib/stdlib_defs.mtlx``)."""
    paths = [p for p in os.environ.get("PXR_MTLX_STDLIB_SEARCH_PATHS", "").split(os.pathsep)
             if p]
    return any(os.path.isfile(os.path.join(p, "stdlib", "stdlib_defs.mtlx")) for p in paths)


def fall_back_from_materialx(stage) -> int:
    """Without the MaterialX standard libraries, Storm still picks a material's
    ``outputs:mtlx:surface`` and renders it grey; where the material also has a
    universal ``outputs:surface`` (``process --material both``), block the MaterialX
    one in the session layer (the edit target) so that Storm renders the
    UsdPreviewSurface network, as a host without MaterialX does. Returns the number of
    materials changed."""
    n = 0
    for prim in stage.Traverse():
        if prim.GetTypeName() != "Material":
            continue
        mx, universal = prim.GetAttribute("outputs:mtlx:surface"), \
            prim.GetAttribute("outputs:surface")
        if mx and universal and mx.HasAuthoredConnections() \
                and universal.HasAuthoredConnections():
            mx.SetConnections([])
            n += 1
    if n:
        print(f"storm_worker: no MaterialX standard libraries: {n} material(s) render "
              "their UsdPreviewSurface network", file=sys.stderr)
    return n


def import_pxr(plugin_path: str | None, mtlx_fallback: str | None = None) -> None:
    """Put bpy's pxr on sys.path (with our schema plugin on PXR_PLUGINPATH_NAME,
    set before the first ``import pxr``) and fill :data:`P` with its modules."""
    if plugin_path:
        paths = [p for p in os.environ.get("PXR_PLUGINPATH_NAME", "").split(os.pathsep) if p]
        if plugin_path not in paths:
            os.environ["PXR_PLUGINPATH_NAME"] = os.pathsep.join([plugin_path, *paths])
    site = bpy_pxr_site_packages()
    # bpy's USD does not find the MaterialX standard libraries by itself: without
    # them every MaterialX network (process --material materialx) renders grey.
    # A search path the user set wins.
    if not os.environ.get("PXR_MTLX_STDLIB_SEARCH_PATHS"):
        mtlx = materialx_libraries(site, mtlx_fallback)
        if mtlx:
            os.environ["PXR_MTLX_STDLIB_SEARCH_PATHS"] = mtlx
    sys.path.insert(0, site)
    from pxr import Gf, Tf, Usd, UsdAppUtils, UsdGeom, UsdLux, UsdSkel

    P.__dict__.update(Gf=Gf, Tf=Tf, Usd=Usd, UsdAppUtils=UsdAppUtils, UsdGeom=UsdGeom,
                      UsdLux=UsdLux, UsdSkel=UsdSkel)


# --------------------------------------------------------------------------- camera

def _normalized(v):
    n = math.sqrt(sum(c * c for c in v))
    if not n > 0 or not math.isfinite(n):
        raise JobError(f"direction {list(v)} has no length")
    return [c / n for c in v]


def _cross(a, b):
    return [a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0]]


def _dot(a, b):
    return sum(x * y for x, y in zip(a, b, strict=True))


def fit_aperture(width: int, height: int, horizontal: float) -> float:
    """Vertical aperture so that FrameRecorder's ``int(float32(width) / float32(h/v))``
    gives exactly ``height`` rows."""
    import numpy as np

    vertical = horizontal * height / width
    for _ in range(64):
        aspect = np.float32(np.float32(horizontal) / np.float32(vertical))
        rows = int(np.float32(width) / aspect)
        if rows == height:
            return float(np.float32(vertical))
        vertical = float(np.nextafter(np.float32(vertical),
                                      np.float32(np.inf if rows < height else 0)))
    return vertical


def skinned_bounds(stage, times):
    """World box of every UsdSkel-skinned mesh's *skinned* points over ``times``.

    ``UsdGeom.BBoxCache`` bounds a SkelRoot from its joints and padding, which
    can cut off a character's head (CesiumMan: 1.15 instead of 1.45 high), so
    the framing camera skins the points instead (blend shapes are ignored)."""
    import numpy as np

    box = P.Gf.Range3d()
    cache = P.UsdSkel.Cache()
    predicate = P.Usd.TraverseInstanceProxies()
    for prim in stage.Traverse(predicate):
        if not prim.IsA(P.UsdSkel.Root):
            continue
        root = P.UsdSkel.Root(prim)
        cache.Populate(root, predicate)
        for binding in cache.ComputeSkelBindings(root, predicate):
            skel_query = cache.GetSkelQuery(binding.GetSkeleton())
            skel_xf = P.UsdGeom.Xformable(binding.GetSkeleton().GetPrim())
            for target in binding.GetSkinningTargets():
                points_attr = P.UsdGeom.PointBased(target.GetPrim()).GetPointsAttr()
                for t in times:
                    points = points_attr.Get(t)
                    xforms = skel_query.ComputeSkinningTransforms(t)
                    if not points or not xforms:
                        continue
                    if not target.ComputeSkinnedPoints(xforms, points, t):
                        continue
                    pts = np.asarray(points, dtype=np.float64).reshape(-1, 3)
                    m = np.array(skel_xf.ComputeLocalToWorldTransform(t), dtype=np.float64)
                    world = pts @ m[:3, :3] + m[3, :3]
                    box.UnionWith(P.Gf.Range3d(P.Gf.Vec3d(*world.min(axis=0)),
                                               P.Gf.Vec3d(*world.max(axis=0))))
    return box


def stage_bounds(stage, times, purposes):
    """World-space aligned box of the stage over ``times`` (union), with skinned
    meshes bounded by their skinned points."""
    tokens = [P.UsdGeom.Tokens.default_, *purposes]
    box = P.Gf.Range3d()
    for t in times:
        cache = P.UsdGeom.BBoxCache(t, tokens, useExtentsHint=True)
        box.UnionWith(cache.ComputeWorldBound(stage.GetPseudoRoot()).ComputeAlignedRange())
    box.UnionWith(skinned_bounds(stage, times))
    if box.IsEmpty():
        raise JobError("the stage has no renderable geometry with extents "
                       "(nothing to frame); give a camera")
    return box


def select_variants(stage, selections: dict) -> None:
    """Select ``{variant set: variant}`` on every prim that has the set (in the
    session layer, the edit target); a variant no prim offers is an error."""
    for vset_name, variant in selections.items():
        found = False
        for prim in stage.Traverse():
            sets = prim.GetVariantSets()
            if sets.HasVariantSet(vset_name):
                vset = sets.GetVariantSet(vset_name)
                if variant not in vset.GetVariantNames():
                    raise JobError(f"{prim.GetPath()}: variant set {vset_name} has no "
                                   f"variant {variant!r} ({', '.join(vset.GetVariantNames())})")
                vset.SetVariantSelection(variant)
                found = True
        if not found:
            raise JobError(f"no prim has the variant set {vset_name} (process the stage first)")


def _corners(box, centre):
    """The 8 corners of a Gf.Range3d, relative to ``centre``."""
    lo, hi = box.GetMin(), box.GetMax()
    return [[(lo, hi)[(i >> k) & 1][k] - centre[k] for k in range(3)] for i in range(8)]


def define_framing_camera(stage, job, times):
    """A perspective camera in the session layer that frames ``frame_box`` (the
    wrinkled region, world ``[lo, hi]``), else the stage's box, seen from
    ``view_dir``, with the image's aspect ratio."""
    width, height = job["width"], job["height"]
    up_axis = P.UsdGeom.GetStageUpAxis(stage)
    up = [0.0, 0.0, 1.0] if up_axis == P.UsdGeom.Tokens.z else [0.0, 1.0, 0.0]
    view = job.get("view_dir") or ([0.0, -1.0, 0.0] if up_axis == P.UsdGeom.Tokens.z
                                   else [0.0, 0.0, 1.0])
    back = _normalized(view)                     # camera +Z (it looks down -Z)
    if abs(_dot(back, up)) > 0.999:              # looking along the up axis
        up = [0.0, 1.0, 0.0] if up_axis == P.UsdGeom.Tokens.z else [0.0, 0.0, -1.0]
    right = _normalized(_cross(up, back))
    cam_up = _cross(back, right)

    whole = stage_bounds(stage, times, job["purposes"])
    region = job.get("frame_box")
    box = (P.Gf.Range3d(P.Gf.Vec3d(*region[0]), P.Gf.Vec3d(*region[1])) if region
           else whole)
    centre = box.GetMidpoint()
    corners = _corners(box, centre)

    focal, h_ap = 50.0, 36.0
    v_ap = fit_aperture(width, height, h_ap)
    tan_h, tan_v = (h_ap / 2) / focal, (v_ap / 2) / focal
    margin = 0.92                                # frame fills 92% of the image
    dist = 0.0
    for c in corners:
        x, y, z = _dot(c, right), _dot(c, cam_up), _dot(c, back)
        dist = max(dist, z + abs(x) / (tan_h * margin), z + abs(y) / (tan_v * margin))
    size = max(box.GetMax()[k] - box.GetMin()[k] for k in range(3)) or 1.0
    dist = max(dist, 1e-3 * size)
    # clip against the whole stage, so that nothing in front of a framed region
    # (a nose before the brow) is cut by the near plane
    depths = [dist - _dot(c, back) for c in (*corners, *_corners(whole, centre))]
    near = max(min(depths) * 0.5, dist * 1e-3)
    far = max(depths) * 2.0 + near

    eye = [centre[k] + dist * back[k] for k in range(3)]
    m = P.Gf.Matrix4d(right[0], right[1], right[2], 0.0,
                    cam_up[0], cam_up[1], cam_up[2], 0.0,
                    back[0], back[1], back[2], 0.0,
                    eye[0], eye[1], eye[2], 1.0)
    camera = P.UsdGeom.Camera.Define(stage, CAMERA_PATH)
    camera.CreateProjectionAttr(P.UsdGeom.Tokens.perspective)
    camera.CreateFocalLengthAttr(focal)
    camera.CreateHorizontalApertureAttr(h_ap)
    camera.CreateVerticalApertureAttr(v_ap)
    camera.CreateClippingRangeAttr(P.Gf.Vec2f(near, far))
    camera.MakeMatrixXform().Set(m)
    return camera


def fit_user_camera(stage, job):
    camera = P.UsdGeom.Camera.Get(stage, job["camera"])
    if not camera:
        prim = stage.GetPrimAtPath(job["camera"])
        what = f"is a {prim.GetTypeName() or 'typeless prim'}" if prim else "does not exist"
        raise JobError(f"camera {job['camera']} {what}, not a UsdGeom.Camera")
    width, height = job["width"], job["height"]
    if job.get("fit_height", True):
        # Keep the horizontal aperture (so the horizontal field of view) and set
        # the vertical one for the requested image aspect, in the session layer.
        h_ap = camera.GetHorizontalApertureAttr().Get()
        camera.GetVerticalApertureAttr().Set(fit_aperture(width, height, float(h_ap)))
    return camera


def camera_record(camera, t, width, height):
    """The view/projection matrices the engine uses for ``camera`` at ``t``."""
    gf_cam = camera.GetCamera(t)
    frustum = gf_cam.frustum
    view = frustum.ComputeViewMatrix()
    proj = frustum.ComputeProjectionMatrix()
    return {
        "camera": str(camera.GetPath()),
        "width": width,
        "height": height,
        "view": [[view[i][j] for j in range(4)] for i in range(4)],
        "projection": [[proj[i][j] for j in range(4)] for i in range(4)],
        "position": list(frustum.GetPosition()),
        "projection_type": "orthographic" if gf_cam.projection == gf_cam.Orthographic
        else "perspective",
    }


# --------------------------------------------------------------------------- light

def camera_axes(camera, t):
    """World directions (right, up, back) of ``camera`` at ``t``; it looks down -back."""
    m = camera.ComputeLocalToWorldTransform(t)
    axes = []
    for row in range(3):
        axes.append(_normalized([m[row][0], m[row][1], m[row][2]]))
    return axes


def auto_light_dir(camera, t):
    """Grazing key light from the camera's upper left: about 30 degrees above a
    surface that faces the camera, so bumps cast strong shading."""
    right, up, back = camera_axes(camera, t)
    return _normalized([-0.6 * r + 0.6 * u + 0.5 * b for r, u, b in zip(right, up, back,
                                                                          strict=True)])


#: The default rig, per light: (weights of the camera's right, up and back axes in
#: the direction towards the light, illuminance). The key comes from the upper left,
#: about 45 degrees off the view axis (it models the wrinkles); the fill from the
#: lower right at about a third of the key (a portrait ratio), so that every normal
#: facing the camera sees the key or the fill; the rim from behind and above
#: outlines the silhouette. (No DomeLight: Storm's needs a texture, and without one
#: it warns on every frame.)
RIG = {
    "Key": ((-0.55, 0.55, 0.63), 0.85),
    "Fill": ((0.7, -0.2, 0.68), 0.35),
    "Rim": ((0.35, 0.6, -0.72), 0.45),
}


def define_light_rig(stage, camera, t, intensity):
    """Key, fill and rim UsdLux.DistantLights placed from the camera's axes, under
    ``LIGHTS_PATH`` in the session layer; returns the key's direction (world, towards
    the light)."""
    right, up, back = camera_axes(camera, t)
    P.UsdGeom.Scope.Define(stage, LIGHTS_PATH)
    key = None
    for name, (w, level) in RIG.items():
        toward = _normalized([w[0] * r + w[1] * u + w[2] * b
                              for r, u, b in zip(right, up, back, strict=True)])
        define_distant_light(stage, toward, level * intensity, f"{LIGHTS_PATH}/{name}")
        key = key or toward
    return key


def define_distant_light(stage, toward, intensity, path=None):
    """A UsdLux.DistantLight (it shines down its local -Z) in the session layer,
    coming from ``toward`` (world direction towards the light)."""
    toward = _normalized(toward)
    helper = [0.0, 1.0, 0.0] if abs(toward[1]) < 0.9 else [1.0, 0.0, 0.0]
    x = _normalized(_cross(helper, toward))
    y = _cross(toward, x)
    m = P.Gf.Matrix4d(x[0], x[1], x[2], 0.0, y[0], y[1], y[2], 0.0,
                    toward[0], toward[1], toward[2], 0.0, 0.0, 0.0, 0.0, 1.0)
    light = P.UsdLux.DistantLight.Define(stage, path or LIGHT_PATH)
    # UsdLux's fallback sun (intensity 50000 over a 0.53 degree disc) gives an
    # illuminance of about 1 in Storm: a white Lambert surface facing it is ~1.
    light.CreateIntensityAttr(SUN_INTENSITY * float(intensity))
    light.CreateAngleAttr(SUN_ANGLE)
    light.MakeMatrixXform().Set(m)
    return light


# --------------------------------------------------------------------------- shading

def smooth_shading(stage):
    """Shade every processed mesh (``SkinWrinklesAPI``) smoothly; returns their paths.

    Storm shades a mesh whose ``subdivisionScheme`` is ``none`` or ``bilinear`` with
    flat normals unless it authors its own (and a skinned mesh's authored normals
    are not used), so the input's facets would show through the wrinkles. Set to
    ``catmullClark`` in the session layer, Storm computes smooth vertex normals at
    every frame; at the default complexity (1.0) it draws the control mesh itself, and
    ``faceVaryingLinearInterpolation = all`` keeps the UVs, so the baked textures
    land where they were baked."""
    smoothed = []
    for prim in stage.Traverse():
        if prim.GetTypeName() != "Mesh" or "SkinWrinklesAPI" not in prim.GetAppliedSchemas():
            continue
        mesh = P.UsdGeom.Mesh(prim)
        if mesh.GetSubdivisionSchemeAttr().Get() not in ("none", "bilinear"):
            continue
        mesh.GetSubdivisionSchemeAttr().Set(P.UsdGeom.Tokens.catmullClark)
        mesh.GetFaceVaryingLinearInterpolationAttr().Set(P.UsdGeom.Tokens.all)
        smoothed.append(str(prim.GetPath()))
    return smoothed


# --------------------------------------------------------------------------- textures

def missing_textures(stage, times, limit: int = 5) -> list[str]:
    """One line per ``UsdUVTexture.inputs:file`` that resolves to no file at one
    of ``times`` (Storm silently shades those with the fallback). ``<UDIM>``
    paths count as missing when no tile exists."""
    problems: list[str] = []
    seen: set[tuple[str, str]] = set()
    for prim in stage.Traverse():
        if prim.GetTypeName() != "Shader":
            continue
        ident = prim.GetAttribute("info:id")
        if not ident or ident.Get() != "UsdUVTexture":
            continue
        attr = prim.GetAttribute("inputs:file")
        if not attr or not attr.HasAuthoredValue():
            continue
        for t in times:
            value = attr.Get(t)
            if value is None or not value.path or (str(prim.GetPath()), value.path) in seen:
                continue
            seen.add((str(prim.GetPath()), value.path))
            if value.resolvedPath:
                continue
            if "<UDIM>" in value.path:
                specs = attr.GetPropertyStack(t)
                layer = specs[0].layer if specs else None
                anchor = os.path.dirname(layer.realPath) if layer and layer.realPath else ""
                pattern = os.path.join(anchor, value.path).replace("<UDIM>", "1[0-9][0-9][0-9]")
                if glob.glob(pattern):
                    continue
            problems.append(f"{prim.GetPath()}.inputs:file: texture {value.path!r} "
                            f"(time {t}) does not resolve to a file")
            if len(problems) >= limit:
                return problems
    return problems


# --------------------------------------------------------------------------- render

HARMLESS = ("invalid enum",)


def _harmless(message: str) -> bool:
    lines = [ln for ln in message.splitlines() if "Error in" in ln or "GL error" in ln]
    return bool(lines) and all(any(h in ln for h in HARMLESS) for ln in lines)


def render(job: dict) -> int:
    t_start = time.perf_counter()
    gl_version = make_gl_context()
    import_pxr(job.get("plugin_path"), job.get("mtlx_libraries"))
    Tf, Usd = P.Tf, P.Usd

    stage_path = job["stage"]
    if not os.path.isfile(stage_path):
        raise JobError(f"stage {stage_path}: no such file")
    try:
        stage = Usd.Stage.Open(stage_path)
    except Tf.ErrorException as exc:
        raise JobError(f"stage {stage_path}: cannot open ({str(exc).strip().splitlines()[-1]})"
                       ) from exc
    if not stage:
        raise JobError(f"stage {stage_path}: cannot open")

    times = [Usd.TimeCode.Default() if t is None else Usd.TimeCode(float(t))
             for t in job["times"]]
    outputs = job["outputs"]
    if len(outputs) != len(times):
        raise JobError("outputs and times differ in length")
    width, height = int(job["width"]), int(job["height"])
    purposes = job.get("purposes") or []
    for p in purposes:
        if p not in ("render", "proxy", "guide"):
            raise JobError(f"unknown purpose {p!r} (render, proxy, guide)")

    stage.SetEditTarget(Usd.EditTarget(stage.GetSessionLayer()))
    select_variants(stage, job.get("variants") or {})
    if not mtlx_libraries_found():
        fall_back_from_materialx(stage)
    if job.get("camera"):
        camera = fit_user_camera(stage, job)
    else:
        camera = define_framing_camera(stage, job, times)
    light = job.get("light_dir", "auto")
    intensity = job.get("light_intensity", 1.0)
    if isinstance(light, str):
        if light not in LIGHT_MODES:
            raise JobError(f"light_dir {light!r}: give x,y,z or one of {', '.join(LIGHT_MODES)}")
        light_dir = auto_light_dir(camera, times[0]) if light == "grazing" else None
    else:
        light_dir = _normalized([float(c) for c in light])
    if light == "auto":
        light_dir = define_light_rig(stage, camera, times[0], intensity)
    elif light_dir is not None:
        define_distant_light(stage, light_dir, intensity)
    smoothed = smooth_shading(stage) if job.get("smooth", True) else []
    camera_light = bool(job.get("camera_light", light == "camera"))

    for line in missing_textures(stage, times):
        print(f"storm_worker: warning: {line}", file=sys.stderr)

    recorder = P.UsdAppUtils.FrameRecorder(RENDERER, True)
    recorder.SetImageWidth(width)
    recorder.SetComplexity(float(job.get("complexity", 1.0)))
    recorder.SetColorCorrectionMode(job.get("color_correction", "sRGB"))
    recorder.SetIncludedPurposes(purposes)
    recorder.SetCameraLightEnabled(camera_light)
    t_setup = time.perf_counter() - t_start

    images = []
    for t, out in zip(times, outputs, strict=True):
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        tmp = f"{out}.tmp{os.getpid()}.png"
        if os.path.exists(tmp):
            os.remove(tmp)
        t0 = time.perf_counter()
        warning = None
        try:
            ok = recorder.Record(stage, camera, t, tmp)
        except Tf.ErrorException as exc:
            ok = os.path.isfile(tmp)
            if not _harmless(str(exc)):
                warning = str(exc).strip()
        if not ok or not os.path.isfile(tmp):
            detail = f": {warning}" if warning else ""
            raise RenderFailure(f"Storm wrote no image for time {t}{detail}")
        os.replace(tmp, out)
        if warning:
            print(f"storm_worker: warning at time {t}: {warning}", file=sys.stderr)
        record = camera_record(camera, t, width, height)
        record.update(path=os.path.abspath(out),
                      time=None if t.IsDefault() else t.GetValue(),
                      seconds=time.perf_counter() - t0)
        images.append(record)
        print(f"rendered {out} (time {t}, {record['seconds']:.2f} s)", flush=True)

    manifest = {
        "stage": os.path.abspath(stage_path),
        "renderer": RENDERER,
        "gl": gl_version,
        "setup_seconds": t_setup,
        "light_dir": light_dir,
        "light_rig": light == "auto",
        "mtlx_stdlib": os.environ.get("PXR_MTLX_STDLIB_SEARCH_PATHS", ""),
        "camera_light": camera_light,
        "smoothed": smoothed,
        "convention": "clip = [x,y,z,1] @ view @ projection; px = (ndc_x+1)/2*W, "
                      "py = (1-ndc_y)/2*H, row 0 at the top",
        "images": images,
    }
    if job.get("manifest"):
        tmp = job["manifest"] + f".tmp{os.getpid()}"
        with open(tmp, "w", encoding="utf-8") as fh:
            json.dump(manifest, fh, indent=1)
        os.replace(tmp, job["manifest"])
    return 0


def probe() -> int:
    gl_version = make_gl_context()
    import_pxr(None)
    from pxr import Plug, Usd

    if not Plug.Registry().GetPluginWithName("hdStorm"):
        raise RenderFailure("the bundled pxr has no hdStorm plugin")
    print(json.dumps({"gl": gl_version, "usd": ".".join(map(str, Usd.GetVersion())),
                      "python": sys.version.split()[0]}))
    return 0


def main(argv: list[str]) -> int:
    if len(argv) != 1:
        print("usage: storm_worker.py JOB.json | --probe", file=sys.stderr)
        return 2
    try:
        if argv[0] == "--probe":
            return probe()
        with open(argv[0], encoding="utf-8") as fh:
            job = json.load(fh)
        return render(job)
    except JobError as exc:
        print(f"storm_worker: error: {exc}", file=sys.stderr)
        return 2
    except RenderFailure as exc:
        print(f"storm_worker: render failed: {exc}", file=sys.stderr)
        return 3


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
