"""Pictures of a build: the knee assembly close up and the robot in its crawl and stand poses.

Offscreen MuJoCo (`MUJOCO_GL=egl` by default, CPU rendering through Mesa works); if no GL context can
be made, the knee parts are drawn with matplotlib instead.
"""

from __future__ import annotations

from pathlib import Path

from .fsutil import write_bytes
from .geometry.parts import part_specs
from .offscreen import use_offscreen_gl


def _png(rgb) -> bytes:
    """PNG bytes of an RGB image (Pillow, which matplotlib already needs; no pyplot import)."""
    import io

    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(rgb).save(buf, format="PNG", optimize=False)
    return buf.getvalue()


class SceneRenderer:
    """Offscreen renderer of one scene file; `shot` returns an RGB image (H, W, 3) at a keyframe."""

    def __init__(self, scene_path: Path, width: int = 800, height: int = 600):
        use_offscreen_gl()
        import mujoco

        self.mj = mujoco
        self.model = mujoco.MjModel.from_xml_path(str(scene_path))
        self.data = mujoco.MjData(self.model)
        self.renderer = mujoco.Renderer(self.model, height, width)

    def close(self):
        self.renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def set_key(self, key: str | None):
        if key is None:
            self.mj.mj_resetData(self.model, self.data)
        else:
            self.mj.mj_resetDataKeyframe(self.model, self.data, self.model.key(key).id)
        self.mj.mj_forward(self.model, self.data)

    def shot(self, key, lookat, distance, azimuth, elevation, hide_collision=True):
        mj = self.mj
        self.set_key(key)
        cam = mj.MjvCamera()
        if isinstance(lookat, str):  # a site name
            lookat = self.data.site(lookat).xpos
        cam.lookat[:] = lookat
        cam.distance, cam.azimuth, cam.elevation = distance, azimuth, elevation
        opt = mj.MjvOption()
        opt.geomgroup[:] = [1, 1, 1, 0 if hide_collision else 1, 0, 0]
        self.renderer.update_scene(self.data, camera=cam, scene_option=opt)
        return self.renderer.render()


#: name -> (keyframe, look-at point or site, distance [m], azimuth [deg], elevation [deg])
SHOTS = {
    "knee_assembly": ("stand", "LF_knee", 0.6, -60.0, -10.0),
    "crawl": ("crawl", (0.0, 0.0, 0.12), 2.2, 135.0, -20.0),
    "stand": ("stand", (0.0, 0.0, 0.35), 2.4, 135.0, -20.0),
}


def render_design_images(out: Path, files: dict, design) -> dict:
    """Write OUT/images/{knee_assembly,crawl,stand}.png; returns their relative paths."""
    out = Path(out)
    rel = {}
    try:
        with SceneRenderer(out / files["scene"]) as r:
            keys = {r.model.key(i).name for i in range(r.model.nkey)}
            for name, (key, lookat, dist, az, el) in SHOTS.items():
                if key not in keys:
                    continue  # a design without a crawl pose
                path = f"images/{name}.png"
                write_bytes(out / path, _png(r.shot(key, lookat, dist, az, el)))
                rel[name] = path
    except Exception:  # no GL context here: fall back to a matplotlib drawing of the parts
        rel = {"knee_assembly": _matplotlib_parts(out, files)}
    return rel


def _matplotlib_parts(out: Path, files: dict) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import trimesh
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = plt.figure(figsize=(6, 6))
    ax = fig.add_subplot(projection="3d")
    colours = {p.name: p.colour for p in part_specs()}
    for name, rel in files.get("meshes", {}).items():
        m = trimesh.load_mesh(out / rel)
        ax.add_collection3d(Poly3DCollection(m.vertices[m.faces], facecolor=colours.get(name, "0.5"),
                                             edgecolor="none", alpha=0.8))
    ax.set_xlim(-0.15, 0.15)
    ax.set_ylim(-0.1, 0.2)
    ax.set_zlim(-0.4, 0.1)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    path = "images/knee_assembly.png"
    (out / "images").mkdir(exist_ok=True)
    fig.savefig(out / path, dpi=100)
    plt.close(fig)
    return path
