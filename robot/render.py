"""Headless rendering (``MUJOCO_GL=egl``): the finished drawing from above, and a video.

Ink is painted into the paper's texture (one texel per canvas unit; row 0 is the plane's
+y edge) and re-uploaded before a frame (~9 ms an upload, robot-notes) — far cheaper than
one geom per ink segment. The video replays the recorded execution: each frame sets the
recorded joint positions and runs ``mj_forward`` on a separate ``MjData`` (kinematics only;
the simulation itself never had its ``qpos`` written).
"""

from __future__ import annotations

import os
from pathlib import Path

import mujoco
import numpy as np

from kgrl.errors import RobotError
from robot.scene import Scene


class PaperTexture:
    """The paper's texture as a numpy view ``(H, W, 3)``; :meth:`upload` pushes it to GL."""

    def __init__(self, model: mujoco.MjModel, name: str = "paper"):
        self.model = model
        self.tid = model.texture(name).id
        w, h, c = model.tex_width[self.tid], model.tex_height[self.tid], model.tex_nchannel[self.tid]
        adr = model.tex_adr[self.tid]
        self.img = model.tex_data[adr:adr + w * h * c].reshape(h, w, c)
        self.img[:] = 255

    def stamp(self, canvas_pts: np.ndarray, color=(20, 20, 120), radius: float = 1.5,
              canvas_size=(600.0, 500.0)) -> None:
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
        raise RobotError(f"headless rendering failed (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): "
                         f"{exc}. On Debian: apt-get install libegl1 libegl-mesa0 "
                         "libgl1-mesa-dri, and set MUJOCO_GL=egl") from None


def _scene_option() -> mujoco.MjvOption:
    opt = mujoco.MjvOption()
    opt.sitegroup[:] = 0  # hide sites (menagerie's red attachment_site, the IK site)
    opt.geomgroup[3] = 0  # collision geoms
    return opt


def render_frames(scene: Scene, execution, out_mp4: str | Path | None, out_png: str | Path,
                  template: np.ndarray | None = None, fps: int = 20, size=(640, 480),
                  png_size=(960, 720),
                  progress: bool = False) -> dict:
    """Render the top-down PNG of the finished drawing and (optionally) the MP4.

    Args:
        template: canvas path ``(n, 2)`` painted faintly first (a printed guide), or None.
    """
    import imageio.v3 as iio

    m = scene.model
    renderer = make_renderer(m, *size)
    tex = PaperTexture(m)
    if template is not None:
        tex.stamp(template, color=(215, 215, 215), radius=0.8)
    ink = execution.ink.array()
    ink_uv = scene.layout.world_to_canvas(ink[:, 1:3]) if len(ink) else np.zeros((0, 2))
    data = mujoco.MjData(m)
    opt = _scene_option()
    q_all = execution.q
    t_all = execution.t
    n_frames = 0
    shadows = m.light_castshadow.copy()
    if out_mp4 is not None:
        import imageio

        m.light_castshadow[:] = 0  # shadows double the frame time; the PNG keeps them
        writer = imageio.get_writer(str(out_mp4), fps=fps, codec="libx264", quality=7,
                                    macro_block_size=8)
        frame_t = np.arange(0, t_all[-1], 1.0 / fps)
        done = 0
        it = frame_t
        if progress:
            from tqdm import tqdm
            it = tqdm(frame_t, desc="render video", unit="frame")
        for ft in it:
            i = min(int(np.searchsorted(t_all, ft)), len(t_all) - 1)
            k = int(np.searchsorted(ink[:, 0], ft)) if len(ink) else 0
            if k > done:
                tex.stamp(ink_uv[done:k])
                done = k
                tex.upload(renderer)
            data.qpos[scene.arm_qpos] = q_all[i]
            data.qpos[scene.pen_qpos] = execution.pen_q[i]
            mujoco.mj_forward(m, data)
            renderer.update_scene(data, camera="three_quarter", scene_option=opt)
            writer.append_data(renderer.render())
            n_frames += 1
        writer.close()
        tex.stamp(ink_uv[done:])
    else:
        tex.stamp(ink_uv)
    m.light_castshadow[:] = shadows
    renderer.close()
    renderer = make_renderer(m, *png_size)
    tex.upload(renderer)
    data.qpos[scene.arm_qpos] = q_all[-1]
    mujoco.mj_forward(m, data)
    renderer.update_scene(data, camera="top", scene_option=opt)
    top = renderer.render()
    iio.imwrite(str(out_png), top)
    renderer.close()
    return {"frames": n_frames, "fps": fps, "png": str(out_png),
            "mp4": str(out_mp4) if out_mp4 else None}


__all__ = ["PaperTexture", "make_renderer", "render_frames"]
