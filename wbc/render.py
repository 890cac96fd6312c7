"""Offscreen rendering (PNG frames, MP4 video) and the interactive viewer.

Headless rendering uses EGL. mujoco picks its GL backend when it is first imported, from
``MUJOCO_GL``; this module sets ``MUJOCO_GL=egl`` with ``setdefault`` (effective if it is
imported first), and when there is no display but mujoco already chose GLFW, :class:`Renderer`
switches mujoco's offscreen context class to EGL. If no GL context can be made it raises a
:class:`~wbc.errors.WbcError` that says so.

MP4 needs the optional ``imageio`` + ``imageio-ffmpeg`` packages; without them
:class:`VideoRecorder` writes numbered PNG frames into a folder instead and says so in
:attr:`VideoRecorder.output`. PNG files are written without extra packages.
"""

from __future__ import annotations

import importlib
import os
import struct
import zlib
from pathlib import Path
from typing import TYPE_CHECKING

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import numpy as np  # noqa: E402

from .errors import InvalidInput, WbcError  # noqa: E402

if TYPE_CHECKING:  # pragma: no cover
    from .plant import MujocoPlant

__all__ = ["Renderer", "VideoRecorder", "save_png", "launch_viewer", "has_mp4"]


def save_png(path: str | Path, image: np.ndarray) -> Path:
    """Write an RGB image (h, w, 3) uint8 as a PNG file (no extra packages)."""
    image = np.ascontiguousarray(image)
    if image.ndim != 3 or image.shape[2] != 3 or image.dtype != np.uint8:
        raise InvalidInput(f"image must be (h, w, 3) uint8, got {image.shape} {image.dtype}")
    h, w, _ = image.shape
    raw = b"".join(b"\x00" + image[row].tobytes() for row in range(h))

    def chunk(tag: bytes, payload: bytes) -> bytes:
        body = tag + payload
        return struct.pack(">I", len(payload)) + body + struct.pack(">I", zlib.crc32(body))

    header = struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0)
    data = b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", header)
    data += chunk(b"IDAT", zlib.compress(raw, 6)) + chunk(b"IEND", b"")
    path = Path(path)
    path.write_bytes(data)
    return path


def has_mp4() -> bool:
    """Whether ``imageio`` with the ffmpeg plugin is installed (MP4 output)."""
    try:
        import imageio.v2  # noqa: F401
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def _use_egl_when_headless() -> None:
    """Without a display, replace mujoco's GLFW offscreen context class by the EGL one."""
    if os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"):
        return
    modules = []
    for name in ("mujoco.rendering.classic.gl_context", "mujoco.gl_context"):
        try:
            modules.append(importlib.import_module(name))
        except ImportError:
            continue
    for module in modules:
        context = getattr(module, "GLContext", None)
        if context is not None and getattr(context, "__module__", "") == "mujoco.glfw":
            try:
                from mujoco.egl import GLContext as EglContext
            except ImportError:  # no EGL library: the Renderer error below says so
                return
            module.GLContext = EglContext  # type: ignore[attr-defined]


class Renderer:
    """Offscreen frames of a MuJoCo model.

    Args:
        model: the MuJoCo model (e.g. ``plant.model``).
        width: image width [px] (at most the model's ``visual.global.offwidth``).
        height: image height [px].
        camera: camera name in the model, or ``None`` for the free camera.
    """

    def __init__(
        self,
        model: mujoco.MjModel,
        *,
        width: int = 640,
        height: int = 480,
        camera: str | None = None,
    ):
        if camera is not None and mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera) < 0:
            names = [model.camera(i).name for i in range(model.ncam)]
            raise InvalidInput(f"unknown camera {camera!r}; valid cameras: {names} or None")
        self.model = model
        self.camera = camera if camera is not None else -1
        _use_egl_when_headless()
        try:
            self._renderer = mujoco.Renderer(model, height=height, width=width)
        except ValueError as err:  # size larger than the offscreen buffer
            raise InvalidInput(str(err)) from None
        except Exception as err:  # no GL context
            raise WbcError(
                f"cannot create an offscreen GL context ({err}); headless rendering needs EGL "
                "(MUJOCO_GL=egl set before mujoco is imported, and libEGL with a GPU or "
                "Mesa driver)"
            ) from err

    def render(self, data: mujoco.MjData) -> np.ndarray:
        """An RGB frame (height, width, 3) uint8 of ``data``'s current state."""
        self._renderer.update_scene(data, camera=self.camera)
        return self._renderer.render().copy()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self) -> Renderer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


class VideoRecorder:
    """Record a plant at a fixed frame rate: call :meth:`capture` every tick, then :meth:`close`.

    Args:
        plant: the plant to film.
        path: output ``.mp4`` file. Without imageio-ffmpeg, PNG frames go to the folder
            ``path`` without suffix (``frame_00000.png``, ...).
        fps: frame rate [1/s] of the video (frames are taken at simulated time ``k / fps``).
        width, height, camera: as for :class:`Renderer`.
    """

    def __init__(
        self,
        plant: MujocoPlant,
        path: str | Path,
        *,
        fps: float = 30.0,
        width: int = 640,
        height: int = 480,
        camera: str | None = None,
        force_png: bool = False,
    ):
        if not (np.isfinite(fps) and fps > 0):
            raise InvalidInput(f"fps must be > 0, got {fps!r}")
        self.plant = plant
        self.fps = float(fps)
        self.renderer = Renderer(plant.model, width=width, height=height, camera=camera)
        self.frames: list[np.ndarray] = []
        path = Path(path)
        self.mp4 = has_mp4() and not force_png
        #: the file (MP4) or folder (PNG frames) written by :meth:`close`
        self.output = path.with_suffix(".mp4") if self.mp4 else path.with_suffix("")
        self._next_frame = 0

    def capture(self) -> bool:
        """Render a frame if the plant time reached the next frame time; return whether it did."""
        if self.plant.t + 1e-9 < self._next_frame / self.fps:
            return False
        self.frames.append(self.renderer.render(self.plant.data))
        self._next_frame += 1
        return True

    def close(self) -> Path:
        """Write the video (or the PNG frames) and release the renderer; return the output."""
        self.renderer.close()
        if self.mp4:
            import imageio.v2 as imageio

            with imageio.get_writer(self.output, fps=self.fps, macro_block_size=1) as writer:
                for frame in self.frames:
                    writer.append_data(frame)  # type: ignore[attr-defined]
        else:
            self.output.mkdir(parents=True, exist_ok=True)
            for k, frame in enumerate(self.frames):
                save_png(self.output / f"frame_{k:05d}.png", frame)
        return self.output


def launch_viewer(plant: MujocoPlant):
    """Open the interactive passive viewer on the plant (needs a display).

    Returns the ``mujoco.viewer`` handle; call ``handle.sync()`` after each ``plant.step()``.

    Raises:
        WbcError: no ``DISPLAY`` (headless); use :class:`VideoRecorder` instead.
    """
    if not os.environ.get("DISPLAY") and not os.environ.get("WAYLAND_DISPLAY"):
        raise WbcError(
            "no display (DISPLAY is not set): the interactive viewer needs one; record a "
            "video with wbc.render.VideoRecorder instead"
        )
    import mujoco.viewer

    return mujoco.viewer.launch_passive(plant.model, plant.data)
