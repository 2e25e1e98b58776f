"""Offscreen video of a MuJoCo run: poses kept during the run, rendered after it with a
camera that frames the arm and the run's name and time burnt in, written as GIF or MP4.

Rendering happens after the run, never in the control loop: with software GL a frame
costs tens of milliseconds, which would stall a realtime clock for many ticks.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import numpy as np

from trajgen.backends.mujoco.model import import_mujoco
from trajgen.errors import BackendError

VIDEO_FORMATS = (".gif", ".mp4")


def has_mp4_writer() -> bool:
    try:
        import imageio_ffmpeg  # noqa: F401
    except ImportError:
        return False
    return True


def write_mp4(path: Path, images, fps: float) -> None:
    """H.264 MP4 of equal-size PIL images at ``fps`` frames/s, with the ffmpeg binary that
    imageio-ffmpeg ships (nothing downloaded, nothing needed on the system)."""
    import imageio_ffmpeg

    width, height = images[0].size
    writer = imageio_ffmpeg.write_frames(str(path), (width, height), fps=fps,
                                         macro_block_size=1, ffmpeg_log_level="error")
    writer.send(None)                                  # start ffmpeg
    try:
        for image in images:
            writer.send(np.ascontiguousarray(np.asarray(image.convert("RGB"))))
    finally:
        writer.close()


def gif_durations(n: int, period_s: float) -> list[int]:
    """Per-frame GIF durations (ms, whole centiseconds) for n frames period_s apart.

    A GIF stores each frame's delay in centiseconds and PIL truncates milliseconds to
    them: one duration of 65 ms (200 Hz, a frame every 13 ticks) was written as 60 ms and
    the GIF played 8 % fast.  Frame k instead lasts from round(k * period) to
    round((k + 1) * period) in centiseconds, so the rounding never accumulates: the GIF
    ends within 5 ms of n * period."""
    ends = [round(100.0 * k * period_s) for k in range(n + 1)]
    return [10 * max(1, b - a) for a, b in zip(ends, ends[1:])]


#: Viewing direction (deg) of the video's camera for a model without an ``overview``
#: camera: from the front right, a little above.
VIDEO_AZIMUTH, VIDEO_ELEVATION = 135.0, -20.0
#: Fractions of the frame's half-width and half-height left free around the arm (more
#: at the top and bottom: the strip :func:`burn_overlay` draws covers the top 1/12).
VIDEO_MARGIN = (0.08, 0.2)


def _arm_corners(model, poses, max_poses: int = 60) -> np.ndarray:
    """World corners (N, 3) of the bounding boxes of every geom but planes and height
    fields (the floor), over up to ``max_poses`` of ``poses`` (each a full qpos)."""
    mujoco = import_mujoco()
    keep = np.flatnonzero(~np.isin(model.geom_type, (int(mujoco.mjtGeom.mjGEOM_PLANE),
                                                     int(mujoco.mjtGeom.mjGEOM_HFIELD))))
    if not keep.size:
        return np.zeros((1, 3))
    signs = np.array([[x, y, z] for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)], float)
    aabb = model.geom_aabb[keep]
    local = aabb[:, None, :3] + signs[None] * aabb[:, None, 3:]          # (G, 8, 3)
    data = mujoco.MjData(model)
    step = max(1, math.ceil(len(poses) / max_poses))
    out = []
    for qpos in list(poses)[::step] + [poses[-1]]:
        data.qpos[:] = qpos
        mujoco.mj_kinematics(model, data)
        xmat = data.geom_xmat[keep].reshape(-1, 3, 3)
        out.append(data.geom_xpos[keep][:, None] + np.einsum("gij,gkj->gki", xmat, local))
    return np.concatenate(out).reshape(-1, 3)


def _view_direction(model, camera: str = "overview") -> tuple[float, float]:
    """(azimuth, elevation) deg of the model's named camera at qpos0, else the default."""
    mujoco = import_mujoco()
    cam = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_CAMERA, camera)
    if cam < 0:
        return VIDEO_AZIMUTH, VIDEO_ELEVATION
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    forward = -data.cam_xmat[cam].reshape(3, 3)[:, 2]         # a camera looks along -z
    return (math.degrees(math.atan2(forward[1], forward[0])),
            math.degrees(math.asin(float(np.clip(forward[2], -1.0, 1.0)))))


def framing_camera(model, poses, *, width: int, height: int):
    """A free camera (``mujoco.MjvCamera``) that frames the arm in every one of ``poses``
    (full qpos each) on a ``width`` x ``height`` image.

    The direction is the model's ``overview`` camera's (so the view its author chose is
    kept), else :data:`VIDEO_AZIMUTH` / :data:`VIDEO_ELEVATION`; the look-at point and
    the distance come from the geoms' bounding boxes over the poses, so the arm fills the
    frame up to :data:`VIDEO_MARGIN`, whatever the model's scale or the camera's placement.
    """
    mujoco = import_mujoco()
    azimuth, elevation = _view_direction(model)
    az, el = math.radians(azimuth), math.radians(elevation)
    forward = np.array([math.cos(el) * math.cos(az), math.cos(el) * math.sin(az),
                        math.sin(el)])
    right = np.cross(forward, [0.0, 0.0, 1.0])
    right /= np.linalg.norm(right)
    up = np.cross(right, forward)
    pts = _arm_corners(model, poses)
    ty = math.tan(math.radians(model.vis.global_.fovy) / 2)
    tx = ty * width / height * (1 - VIDEO_MARGIN[0])
    ty *= 1 - VIDEO_MARGIN[1]

    def fit(lookat):
        """The distance that frames every point seen towards lookat, and the points'
        image coordinates (tan units) from there."""
        rel = pts - lookat
        x, y, z = rel @ right, rel @ up, rel @ forward
        # A point at depth distance + z from the camera is in the frame when
        # |x| <= tx (distance + z), and likewise for y.
        distance = max(float(np.max(np.maximum(np.abs(x) / tx, np.abs(y) / ty) - z)), 1e-3)
        return distance, x / (distance + z), y / (distance + z)

    lookat = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    for _ in range(4):
        # Centre the projected extents (in perspective, nearer parts look larger): an
        # image offset of u tan units is u * distance in the world at the look-at point.
        distance, u, v = fit(lookat)
        lookat = lookat + distance * (right * 0.5 * (u.min() + u.max())
                                      + up * 0.5 * (v.min() + v.max()))
    distance, _, _ = fit(lookat)
    camera = mujoco.MjvCamera()
    camera.type = mujoco.mjtCamera.mjCAMERA_FREE
    camera.lookat[:] = lookat
    camera.distance = distance
    camera.azimuth, camera.elevation = azimuth, elevation
    return camera


def _font(size: int):
    from PIL import ImageFont

    try:
        return ImageFont.load_default(size=size)
    except TypeError:                  # a Pillow without FreeType: its one bitmap font
        return ImageFont.load_default()


def burn_overlay(image, left: str, right: str):
    """``image`` (PIL, RGB) with a dark strip across its top holding ``left`` (the run's
    name, cut to fit) and ``right`` (the time), legible on sky and floor alike."""
    from PIL import ImageDraw

    draw = ImageDraw.Draw(image, "RGBA")
    font = _font(max(10, image.height // 20))      # a strip of about 1/12 the height
    pad = 3
    rw = draw.textlength(right, font=font)
    height = font.getbbox("Tg")[3] + 2 * pad
    draw.rectangle((0, 0, image.width, height), fill=(0, 0, 0, 150))
    room = image.width - rw - 4 * pad
    while left and draw.textlength(left, font=font) > room:
        left = left[:-2] + "…" if len(left) > 2 else ""
    draw.text((pad, pad), left, fill=(255, 255, 255, 255), font=font)
    draw.text((image.width - rw - pad, pad), right, fill=(255, 255, 255, 255), font=font)
    return image




def check_video_path(path: str | os.PathLike) -> Path:
    """The video path, if its format can be written here; else a BackendError."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in VIDEO_FORMATS:
        raise BackendError("video format not supported", key="video", value=str(path),
                           expected="a .gif or .mp4 path")
    if suffix == ".mp4" and not has_mp4_writer():
        raise BackendError("an .mp4 video needs imageio-ffmpeg, which is not installed",
                           key="video", value=str(path),
                           expected="pip install 'trajgen[video]', or a .gif path")
    return path


class VideoRecorder:
    """Records a run of ``model`` at ``rate_hz`` to ``path`` (.gif or .mp4), about 15
    frames per second, titled ``title``.

    :meth:`open` makes the offscreen renderer (a BackendError when there is no GL),
    :meth:`capture` keeps one pose (time s, full qpos) every ``frame_every`` ticks, and
    :meth:`save` renders and writes them.
    """

    WIDTH, HEIGHT = 320, 240
    FRAMES_PER_S = 15
    #: Largest shadow map the video renders with (px a side).  MuJoCo's default, 4096,
    #: is a 16-Mpixel depth pass per frame: most of a frame's cost in software GL (136
    #: ms of CPU a 320x240 frame at 4096, 61 ms at 1024 on the test machine), for a
    #: shadow no sharper on a 320 x 240 frame.
    SHADOW_SIZE = 1024

    def __init__(self, model, path: Path, title: str, rate_hz: float):
        self.model, self.path, self.title, self.rate_hz = model, Path(path), title, rate_hz
        self.frame_every = max(1, round(rate_hz / self.FRAMES_PER_S))
        self.frames: list[tuple[float, np.ndarray]] = []
        self._renderer = None
        self._ticks = 0

    def open(self) -> None:
        mujoco = import_mujoco()
        quality = self.model.vis.quality
        shadow = quality.shadowsize
        quality.shadowsize = min(shadow, self.SHADOW_SIZE)   # read when the context is made
        try:
            self._renderer = mujoco.Renderer(self.model, height=self.HEIGHT, width=self.WIDTH)
        except Exception as exc:     # mujoco.FatalError, or a GL library that is missing
            raise BackendError(f"offscreen rendering for --video failed ({exc}); set "
                               "MUJOCO_GL=egl (or osmesa) before starting, or drop "
                               "--video", key="video", value=str(self.path)) from None
        finally:
            quality.shadowsize = shadow
        self.frames = []
        self._ticks = 0

    def tick(self, data) -> None:
        """Called once per control tick with the simulation's data: keeps the first pose
        and every ``frame_every``-th after it (only the time and qpos, nothing is
        rendered here), so any run that sent a tick has a video."""
        if self._ticks % self.frame_every == 0:
            self.frames.append((float(data.time), data.qpos.copy()))
        self._ticks += 1

    def save(self, progress=None) -> None:
        """Render the kept poses and write the file; nothing when none was kept.
        ``progress(frames rendered, frames)`` is called as it goes."""
        if self._renderer is None:
            return
        try:
            if self.frames:
                self._write(self._render(progress))
        finally:
            self._renderer.close()
            self._renderer = None

    def _render(self, progress=None) -> list:
        from PIL import Image

        mujoco = import_mujoco()
        scratch = mujoco.MjData(self.model)
        width, height = self._renderer.width, self._renderer.height
        camera = framing_camera(self.model, [q for _, q in self.frames], width=width,
                                height=height)
        images = []
        for i, (t, qpos) in enumerate(self.frames):
            if progress is not None:
                progress(i, len(self.frames))
            scratch.qpos[:] = qpos
            mujoco.mj_forward(self.model, scratch)
            self._renderer.update_scene(scratch, camera=camera)
            image = Image.fromarray(self._renderer.render().copy())
            images.append(burn_overlay(image, self.title or "", f"t = {t:.2f} s"))
        if progress is not None:
            progress(len(self.frames), len(self.frames))
        return images

    def _write(self, images: list) -> None:
        fps = self.rate_hz / self.frame_every
        if self.path.suffix.lower() == ".mp4":
            write_mp4(self.path, images, fps)
            return
        images[0].save(self.path, save_all=True, append_images=images[1:],
                       duration=gif_durations(len(images), 1.0 / fps), loop=0)
