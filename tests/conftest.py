"""Shared test fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="session")
def shared_robots() -> Path:
    """The reference robot descriptions in ../shared/robots (present in CI)."""
    return REPO.parent / "shared" / "robots"


def write_spec_robot(folder: Path, name: str = "mini_nico", mesh: bool = False) -> Path:
    """A robot that is no built-in: NICO's URDF and spec copied into `folder` and renamed (with `mesh`, its
    torso also draws a mesh file, meshes/torso.stl, that a bundle must carry). Returns the spec's path."""
    import yaml

    from dirigent.robots.robot import ASSETS

    folder.mkdir(parents=True, exist_ok=True)
    urdf = (ASSETS / "nico.urdf").read_text().replace('<robot name="nico">', f'<robot name="{name}">')
    if mesh:
        visual = '<visual><geometry><mesh filename="meshes/torso.stl"/></geometry></visual>'
        urdf = urdf.replace('<link name="torso:11">', f'<link name="torso:11">\n    {visual}', 1)
        (folder / "meshes").mkdir(exist_ok=True)
        (folder / "meshes" / "torso.stl").write_bytes(b"solid torso\nendsolid torso\n")
    (folder / f"{name}.urdf").write_text(urdf)
    spec = yaml.safe_load((ASSETS / "nico.yaml").read_text())
    spec.update(name=name, urdf=f"{name}.urdf")
    if spec.get("collision"):  # the self-collision model the spec names travels too
        (folder / f"{name}_collision.json").write_bytes((ASSETS / spec["collision"]).read_bytes())
        spec["collision"] = f"{name}_collision.json"
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec, sort_keys=False))
    return path


@pytest.fixture(scope="session")
def spec_robot_writer():
    """`write_spec_robot` itself, for fixtures of a wider scope than `spec_robot`."""
    return write_spec_robot


@pytest.fixture
def spec_robot(tmp_path: Path):
    """A factory: spec_robot(folder=None, **kw) -> the spec path of a robot that is no built-in."""

    def make(folder: Path | None = None, **kw) -> Path:
        return write_spec_robot(folder or tmp_path / "robot_src", **kw)

    return make
