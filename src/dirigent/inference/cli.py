"""`dirigent predict --run RUN IMAGE... [--steps 1|50] [--json OUT]`: joint values for images.

Prints (or writes to OUT) a JSON list with one entry per image:
``{"image": PATH, "actions": {action name: value}}``, values in radians (hand motors in motor units), inside
the robot's limits. Errors (missing checkpoint, another robot, a corrupt checkpoint, a file that is not an
image) are reported on stderr naming the file, with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from dirigent.utils.io import write_json_atomic


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "images", nargs="+", metavar="IMAGE", help="image files (any size; resized to the model's)"
    )
    parser.add_argument(
        "--run",
        required=True,
        type=Path,
        help="a run folder (uses checkpoints/last/pretrained_model) or a pretrained_model folder",
    )
    parser.add_argument(
        "--steps",
        type=int,
        default=None,
        help="denoising steps: 1 (the paper's default) or e.g. 50 DDIM steps",
    )
    parser.add_argument("--json", type=Path, default=None, metavar="OUT", help="write the JSON here instead")
    parser.add_argument(
        "--robot",
        default=None,
        help="refuse the checkpoint unless it is for this robot (built-in name or spec file)",
    )
    parser.add_argument("--device", default=None, help="cpu, cuda, ... (default: cuda if available)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the starting noise")
    parser.add_argument("--batch-size", type=int, default=16, help="images per forward pass")
    parser.add_argument(
        "--render",
        type=Path,
        default=None,
        metavar="DIR",
        help="also write DIR/<image name>.png: the image beside NICOL rendered in the predicted pose",
    )


def run(args: argparse.Namespace) -> int:
    from dirigent.inference.images import ImageError, load_rgb
    from dirigent.inference.imitator import Imitator
    from dirigent.utils.device import default_device

    device = args.device or str(default_device())
    try:
        robot = None
        if args.robot is not None:
            from dirigent.robots import load_robot

            robot = load_robot(args.robot)
        imitator = Imitator.from_pretrained(
            args.run, steps=args.steps, device=device, seed=args.seed, robot=robot
        )
    except (FileNotFoundError, ValueError, KeyError) as e:
        print(f"dirigent predict: error: {e}", file=sys.stderr)
        return 2
    try:
        # Decode every image first, so a bad file fails before any model time is spent.
        frames = [load_rgb(p, imitator.image_size, name=p) for p in args.images]
    except ImageError as e:
        print(f"dirigent predict: error: {e}", file=sys.stderr)
        return 2
    results = []
    step = max(1, args.batch_size)
    for i in range(0, len(frames), step):
        q = imitator.predict_batch(frames[i : i + step])
        for path, row in zip(args.images[i : i + step], q, strict=True):
            results.append(
                {
                    "image": str(path),
                    "actions": {n: float(v) for n, v in zip(imitator.action_names, row, strict=True)},
                }
            )
    if args.render is not None:
        import numpy as np
        from PIL import Image

        from dirigent.inference.side_by_side import side_by_side
        from dirigent.robots.render import RobotRenderer

        renderer = RobotRenderer(imitator.policy.robot, 240, ghost=False)
        args.render.mkdir(parents=True, exist_ok=True)
        for k, (path, res) in enumerate(zip(args.images, results, strict=True)):
            q = np.array([res["actions"][n] for n in imitator.action_names], dtype=np.float32)
            full = np.asarray(Image.open(path).convert("RGB"))
            picture = side_by_side(full, renderer.render(q), [(Path(path).name, (255, 255, 255))])
            out = args.render / f"{k:03d}_{Path(path).stem}.png"
            Image.fromarray(picture).save(out)
            res["render"] = str(out)
        renderer.close()
    if args.json is not None:
        write_json_atomic(args.json, results)
        print(f"wrote {len(results)} predictions to {args.json}", file=sys.stderr)
    else:
        print(json.dumps(results, indent=2))
    return 0
