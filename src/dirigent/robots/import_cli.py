"""`dirigent robots import URDF --out DIR`: a robot folder from a humanoid's URDF (see robots/importer.py).

`URDF` may be a file or `example-robot-data:NAME` for a robot of the example-robot-data package
(g1, talos, baxter, ...: `--list-examples` prints them).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from .examples import EXAMPLES, example_urdf
from .importer import ImportOptions, import_urdf
from .workspace import BOX_MIN_DEPTH


def _pairs(values: list[str], flag: str) -> dict[str, str]:
    out = {}
    for v in values or []:
        key, sep, val = v.partition("=")
        if not sep or not key or not val:
            raise SystemExit(f"{flag} {v!r}: expected NAME=VALUE")
        out[key] = val
    return out


def _vector(text: str, flag: str) -> tuple[float, float, float]:
    try:
        vals = tuple(float(eval_number(x)) for x in text.split(","))
    except ValueError:
        vals = ()
    if len(vals) != 3:
        raise SystemExit(f"{flag} {text!r}: expected three numbers X,Y,Z")
    return vals  # type: ignore[return-value]


def eval_number(text: str) -> float:
    from .spec import _number

    return _number(text.strip(), "number")


def configure(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("urdf", nargs="?", help="the URDF file, or example-robot-data:NAME")
    parser.add_argument("--out", help="robot folder to write (robot.yaml, robot.urdf, meshes/, import.json)")
    parser.add_argument("--name", help="robot name (default: the URDF's)")
    parser.add_argument("--hand", action="append", metavar="SIDE=LINK", help="the right / left hand link")
    parser.add_argument("--camera", metavar="LINK", help="the link the eye camera sits at")
    parser.add_argument(
        "--camera-offset",
        default="0,0,0",
        metavar="X,Y,Z",
        help="camera position from that link, metres, in the base frame",
    )
    parser.add_argument(
        "--lock",
        action="append",
        metavar="JOINT=VALUE",
        help="lock a joint that is not an arm or hand joint at VALUE (default 0)",
    )
    parser.add_argument(
        "--root-rpy",
        default="0,0,0",
        metavar="R,P,Y",
        help="turn the old root so x points forward, y left, z up (radians; pi allowed)",
    )
    parser.add_argument(
        "--package-dir",
        action="append",
        metavar="PKG=PATH",
        help="where package://PKG/ mesh paths point (default: found above the URDF)",
    )
    parser.add_argument(
        "--max-faces",
        type=int,
        default=60_000,
        help="decimate the visual meshes to about this many faces in all (0: keep them)",
    )
    parser.add_argument(
        "--box-depth",
        type=float,
        default=BOX_MIN_DEPTH,
        metavar="M",
        help="the least depth of the boxes the arms move through in a recording, metres (0: NICOL's boxes "
        "scaled by the arm's length alone)",
    )
    parser.add_argument("--list-examples", action="store_true", help="list the example-robot-data humanoids")


def run(args: argparse.Namespace) -> int:
    if args.list_examples:
        for name, (rel, note) in EXAMPLES.items():
            print(f"example-robot-data:{name:<10} {rel}  ({note})")
        return 0
    if not args.urdf or not args.out:
        raise SystemExit("dirigent robots import: give URDF and --out DIR (or --list-examples)")
    try:
        urdf = example_urdf(args.urdf) if args.urdf.startswith("example-robot-data:") else Path(args.urdf)
    except ValueError as e:
        print(f"dirigent robots import: {e}", file=sys.stderr)
        return 2
    hands = _pairs(args.hand, "--hand")
    bad = sorted(set(hands) - {"right", "left"})
    if bad:
        raise SystemExit(f"--hand: side must be right or left, got {bad}")
    try:
        locks = {k: eval_number(v) for k, v in _pairs(args.lock, "--lock").items()}
    except ValueError as e:
        raise SystemExit(f"--lock: {e}") from None
    opts = ImportOptions(
        name=args.name,
        hands=hands,
        camera=args.camera,
        camera_offset=_vector(args.camera_offset, "--camera-offset"),
        locks=locks,
        root_rpy=_vector(args.root_rpy, "--root-rpy"),
        package_dirs={k: Path(v) for k, v in _pairs(args.package_dir, "--package-dir").items()},
        max_faces=args.max_faces or None,
        box_depth=args.box_depth,
    )
    try:
        result = import_urdf(urdf, args.out, opts)
    except ValueError as e:
        print(f"dirigent robots import: {e}", file=sys.stderr)
        return 2
    print(f"wrote {result.spec_path} (robot {result.info['name']})")
    print("decided:")
    for d in result.decisions:
        print(f"  - {d}")
    print("please check:")
    for c in result.checks:
        print(f"  - {c}")
    print(f"then: dirigent robots show {result.spec_path}")
    return 0
