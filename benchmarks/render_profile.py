"""Where the simulator's render time goes, per frame: pose, MuJoCo's scene update (skinning), the GL draw with
and without the person, and the sensor noise.

    .venv/bin/python benchmarks/render_profile.py [--resolution 128 256] [--frames 200]

One default participant, one random room, NICOL's eye camera, in this process (the GL backend `sim record`
uses: EGL, else OSMesa). "draw" is mujoco.Renderer.render (rasterising + reading the pixels back); "draw, no
person" hides the person's skin, so the difference is what the person's mesh costs; "render()" is the whole
SceneRenderer.render call a recording makes (noise included).
"""

from __future__ import annotations

import argparse
import json
import sys
import time

import numpy as np


def profile(resolution: int, frames: int) -> dict[str, float]:
    import dirigent.sim  # noqa: F401  (sets MUJOCO_GL before mujoco is imported)
    from dirigent.robots import load_robot
    from dirigent.sim.participants import load_participants
    from dirigent.sim.scene import SceneRenderer, random_style

    person = load_participants(count=1)[0]
    cam = load_robot("nicol").camera_pose().double().numpy()
    r = SceneRenderer(person, random_style(np.random.default_rng(0)), cam, resolution)
    t = dict.fromkeys(("pose", "scene update", "draw", "draw, no person", "render()"), 0.0)
    try:
        for i in range(frames + 5):
            q = {"l": np.full(6, 1e-3 * i), "r": np.full(6, -1e-3 * i)}
            marks = [time.perf_counter()]
            r.set_pose(q)
            marks.append(time.perf_counter())
            r.renderer.update_scene(r.data, camera="eye")
            marks.append(time.perf_counter())
            r.renderer.render(out=r._pixels)
            marks.append(time.perf_counter())
            r.renderer.update_scene(r.data, camera="eye", scene_option=r._hidden)
            marks.append(time.perf_counter())
            r.renderer.render(out=r._pixels)
            marks.append(time.perf_counter())
            r.render(q)
            marks.append(time.perf_counter())
            if i >= 5:  # warm-up frames are not counted
                d = np.diff(marks)
                for key, dt in zip(("pose", "scene update", "draw"), d[:3], strict=True):
                    t[key] += dt
                t["draw, no person"] += d[4]
                t["render()"] += d[5]
        out = {k: round(1000 * v / frames, 2) for k, v in t.items()}
        out.update(skin_vertices=int(r.model.nskinvert), skin_faces=int(r.model.nskinface))
        return out
    finally:
        r.close()


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--resolution", type=int, nargs="+", default=[128, 256])
    ap.add_argument("--frames", type=int, default=200)
    args = ap.parse_args(argv)
    from dirigent.utils.device import cpu_info

    per_frame = {str(res): profile(res, args.frames) for res in args.resolution}
    result = {"cpu": cpu_info(), "ms_per_frame": per_frame}
    print(json.dumps(result, indent=1))
    return 0


if __name__ == "__main__":
    sys.exit(main())
