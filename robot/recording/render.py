"""Headless rendering (``MUJOCO_GL=egl``): the finished drawing from above, and a video.

Ink is painted into the paper's texture (one texel per canvas unit; row 0 is the plane's
+y edge) and re-uploaded before a frame (milliseconds an upload) — far cheaper than
one geom per ink segment. The video replays the recorded execution: each frame sets the
recorded joint positions and runs ``mj_forward`` on a separate ``MjData`` (kinematics only;
the simulation itself never had its ``qpos`` written).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import NamedTuple

import mujoco
import numpy as np

from kgrl.errors import RobotError
from robot.scene.build import Scene

TEMPLATE_RGB = (150, 155, 180)
"""Colour of the standard trajectory printed faintly on the worksheet."""
INK_RGB = ((20, 20, 120), (235, 140, 20), (215, 25, 25))
"""``drawing.png``'s ink on the stroke, beside it (past the line's half-width) and stray (past
the near band): what else the pen drew shows in a second and third colour."""


class PaperTexture:
    """The paper's texture as a numpy view ``(H, W, 3)``; :meth:`upload` pushes it to GL."""

    def __init__(self, model: mujoco.MjModel, name: str = "paper"):
        self.model = model
        self.tid = model.texture(name).id
        w, h, c = model.tex_width[self.tid], model.tex_height[self.tid], model.tex_nchannel[self.tid]
        adr = model.tex_adr[self.tid]
        self.img = model.tex_data[adr : adr + w * h * c].reshape(h, w, c)
        self.img[:] = 255

    def stamp(
        self, canvas_pts: np.ndarray, color=(20, 20, 120), radius: float = 1.5, canvas_size=(600.0, 500.0)
    ) -> None:
        """Paint disks at canvas points ``(n, 2)`` (units); texel = unit scaled to the texture."""
        if len(canvas_pts) == 0:
            return
        h, w = self.img.shape[:2]
        sx, sy = w / canvas_size[0], h / canvas_size[1]
        x = canvas_pts[:, 0] * sx
        y = (h - 1) - canvas_pts[:, 1] * sy
        r = int(np.ceil(radius))
        for dx in range(-r, r + 1):
            for dy in range(-r, r + 1):
                if dx * dx + dy * dy <= radius * radius:
                    xi = np.clip(np.rint(x + dx).astype(int), 0, w - 1)
                    yi = np.clip(np.rint(y + dy).astype(int), 0, h - 1)
                    self.img[yi, xi] = color

    def upload(self, renderer: mujoco.Renderer) -> None:
        mujoco.mjr_uploadTexture(self.model, renderer._mjr_context, self.tid)


def make_renderer(model: mujoco.MjModel, width: int = 640, height: int = 480) -> mujoco.Renderer:
    os.environ.setdefault("MUJOCO_GL", "egl")
    try:
        return mujoco.Renderer(model, height, width)
    except Exception as exc:
        raise RobotError(
            f"headless rendering failed (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
            f"{exc}. On Debian: apt-get install libegl1 libegl-mesa0 "
            "libgl1-mesa-dri, and set MUJOCO_GL=egl"
        ) from None


def _scene_option() -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0  # hide sites (menagerie's red attachment_site, the IK site)
    opt.geomgroup[3] = 0  # collision geoms
    return opt


def _segment(job: dict) -> dict:
    """Render video frames ``job["frames"]`` (times, s) of a recorded execution to an MP4
    segment; run in a worker process (its own EGL context)."""
    import imageio

    if job["workers"] > 1:  # Mesa's software renderer: one thread per process, a process per core
        os.environ.setdefault("LP_NUM_THREADS", "1")
    m = job["model"]
    renderer = make_renderer(m, *job["size"])
    tex = PaperTexture(m)
    if job["template"] is not None:
        tex.stamp(job["template"], color=TEMPLATE_RGB, radius=1.0)
    ink_t, ink_uv = job["ink_t"], job["ink_uv"]
    t_all, q_all, pen_all = job["t"], job["q"], job["pen_q"]
    frames = job["frames"]
    done = int(np.searchsorted(ink_t, frames[0])) if len(frames) else 0
    tex.stamp(ink_uv[:done])  # the ink drawn before this segment starts
    tex.upload(renderer)
    data = mujoco.MjData(m)
    opt = _scene_option()
    m.light_castshadow[:] = 0  # shadows double the frame time; the PNG keeps them
    # the floor's mirror pass draws the whole scene a second time and changes no pixel seen
    # from the video's camera (docs/experiments.md, Benchmarks: the same MP4 without it, faster)
    no_mirror = mujoco.mjtRndFlag.mjRND_REFLECTION
    writer = imageio.get_writer(
        job["out"],
        fps=job["fps"],
        codec="libx264",
        quality=7,
        macro_block_size=8,  # one encoder thread: the cores render
        ffmpeg_params=["-preset", "veryfast", "-threads", "1"],
    )
    for ft in frames:
        i = min(int(np.searchsorted(t_all, ft)), len(t_all) - 1)
        k = int(np.searchsorted(ink_t, ft))
        if k > done:
            tex.stamp(ink_uv[done:k])
            done = k
            tex.upload(renderer)
        data.qpos[job["arm_qpos"]] = q_all[i]
        data.qpos[job["pen_qpos"]] = pen_all[i]
        mujoco.mj_forward(m, data)
        renderer.update_scene(data, camera="three_quarter", scene_option=opt)
        renderer.scene.flags[no_mirror] = 0
        writer.append_data(renderer.render())
    writer.close()
    renderer.close()
    return {"frames": len(frames), "out": job["out"]}


def _concat(segments: list[str], out: Path) -> None:
    """Join MP4 segments without re-encoding (ffmpeg's concat demuxer, imageio-ffmpeg's binary)."""
    import subprocess

    import imageio_ffmpeg

    lst = out.with_suffix(".segments.txt")
    lst.write_text("".join(f"file '{Path(s).resolve()}'\n" for s in segments))
    tmp = out.with_name(f".{out.stem}.tmp.mp4")
    try:
        r = subprocess.run(
            [
                imageio_ffmpeg.get_ffmpeg_exe(),
                "-y",
                "-loglevel",
                "error",
                "-f",
                "concat",
                "-safe",
                "0",
                "-i",
                str(lst),
                "-c",
                "copy",
                str(tmp),
            ],
            capture_output=True,
            text=True,
        )
        if r.returncode != 0:
            raise RobotError(f"joining the video segments failed: {r.stderr.strip()}")
        tmp.replace(out)
    finally:
        lst.unlink(missing_ok=True)
        tmp.unlink(missing_ok=True)
        for seg in segments:
            Path(seg).unlink(missing_ok=True)


def render_video(
    scene: Scene,
    execution,
    out_mp4: str | Path,
    template: np.ndarray | None = None,
    fps: int = 20,
    size=(640, 480),
    workers: int = 0,
    progress: bool = False,
) -> dict:
    """The drawing's video, replayed from the recorded joints, frames split over ``workers``
    processes (0: one per core) that each render a contiguous segment; the segments are
    joined without re-encoding. Each worker has its own EGL context (spawned, not forked:
    a forked GL context is not safe) and uses the GPU's EGL where one exists; on Mesa's
    software renderer each worker rasterises on one thread (``LP_NUM_THREADS=1``): two such
    processes are faster here than one process with two threads."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    out = Path(out_mp4)
    ink = execution.ink.array()
    ink_uv = scene.layout.world_to_canvas(ink[:, 1:3]) if len(ink) else np.zeros((0, 2))
    frame_t = np.arange(0, execution.t[-1], 1.0 / fps)
    n = workers or os.cpu_count() or 1
    n = max(1, min(n, len(frame_t) // 20 or 1))  # a segment of < 20 frames is not worth a process
    chunks = np.array_split(frame_t, n)
    base = {
        "model": scene.model,
        "size": size,
        "template": template,
        "ink_t": ink[:, 0] if len(ink) else np.zeros(0),
        "ink_uv": ink_uv,
        "t": execution.t,
        "q": execution.q,
        "pen_q": execution.pen_q,
        "arm_qpos": scene.arm_qpos,
        "pen_qpos": scene.pen_qpos,
        "fps": fps,
        "workers": n,
    }
    jobs = [{**base, "frames": c, "out": str(out.with_name(f".{out.stem}.part{i}.mp4"))} for i, c in enumerate(chunks)]
    if n == 1:
        _segment(jobs[0])
    else:
        os.environ.setdefault("MUJOCO_GL", "egl")  # the workers inherit it before importing mujoco
        with ProcessPoolExecutor(n, mp_context=mp.get_context("spawn")) as ex:
            it = ex.map(_segment, jobs)
            if progress:
                from kgrl.progress import progress_bar

                it = progress_bar(
                    it, total=n, desc=f"render video ({len(frame_t)} frames, {n} processes)", unit="segment"
                )
            list(it)
    _concat([j["out"] for j in jobs], out)
    return {"frames": int(len(frame_t)), "processes": n, "fps": fps, "mp4": str(out)}


class Guide(NamedTuple):
    """What ``drawing.png`` shows besides the ink, and how the ink is coloured.

    Attributes:
        template: canvas path ``(n, 2)`` painted faintly first (a printed guide), or None.
        strokes: the standard trajectory (or :class:`kgrl.task.line.Strokes`): the ink is
            coloured by its distance to it, ``bands`` (the line's and the near band's
            half-widths, canvas units) apart (:data:`INK_RGB`); None: one colour.
    """

    template: np.ndarray | None = None
    strokes: object = None
    bands: tuple[float, float] = (3.0, 10.0)


class Video(NamedTuple):
    """How ``drawing.mp4`` is rendered (:func:`render_video`): frames per second, frame size
    ``(width, height)`` in pixels, rendering processes (0: one per core), a progress bar."""

    fps: int = 20
    size: tuple[int, int] = (640, 480)
    workers: int = 0
    progress: bool = False


def render_frames(
    scene: Scene,
    execution,
    out_mp4: str | Path | None,
    out_png: str | Path,
    guide: Guide = Guide(),
    video: Video = Video(),
    png_size=(960, 720),
) -> dict:
    """Render the top-down PNG of the finished drawing (``png_size`` pixels) and, unless
    ``out_mp4`` is None, the MP4 (``video``); ``guide``: the sheet's guide and ink colours."""
    import imageio.v3 as iio

    m = scene.model
    info = {"frames": 0, "fps": video.fps, "mp4": None}
    if out_mp4 is not None:
        info = render_video(
            scene, execution, out_mp4, guide.template, video.fps, video.size, video.workers, video.progress
        )
    tex = _paint(PaperTexture(m), scene, execution, guide)
    renderer = make_renderer(m, *png_size)
    tex.upload(renderer)
    data = mujoco.MjData(m)
    data.qpos[scene.arm_qpos] = execution.q[-1]
    data.qpos[scene.pen_qpos] = execution.pen_q[-1]
    mujoco.mj_forward(m, data)
    renderer.update_scene(data, camera="top", scene_option=_scene_option())
    iio.imwrite(str(out_png), renderer.render())
    renderer.close()
    return {**info, "png": str(out_png)}


def _paint(tex: PaperTexture, scene: Scene, execution, guide: Guide) -> PaperTexture:
    """The guide, then the ink over it (on the stroke, beside it, stray: each in its colour,
    the stray ink on top), stamped into the paper's texture."""
    if guide.template is not None:
        tex.stamp(guide.template, color=TEMPLATE_RGB, radius=1.0)
    ink = execution.ink.array()
    uv = scene.layout.world_to_canvas(ink[:, 1:3]) if len(ink) else np.zeros((0, 2))
    if guide.strokes is None or not len(uv):
        tex.stamp(uv)
    else:
        band = np.digitize(guide.strokes.distance(uv), guide.bands)
        for b, rgb in enumerate(INK_RGB):
            tex.stamp(uv[band == b], color=rgb)
    return tex


__all__ = ["PaperTexture", "Guide", "Video", "make_renderer", "render_frames", "render_video"]
