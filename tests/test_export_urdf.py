"""URDF export: the loader applies the sidecar and reproduces the model; files are staged and refused safely."""

import os
import shutil
from pathlib import Path

import numpy as np
import pytest

import mfid
from _export_models import dynamics_informed_model, physical_model, prismatic_urdf, rel
from mfid.export import export_model, export_urdf, friction_sidecar_path, load_friction_sidecar, load_urdf
from mfid.models import PhysicalModel

LOAD_TOL = 1e-10  # relative: the loaded URDF + sidecar vs the identified model (repr-exact numbers, rounding)


@pytest.mark.parametrize("name", ["planar2", "ur5", "panda", "slider"])
def test_load_urdf_reproduces_the_model(name, tmp_path):
    model = physical_model(name, robot=prismatic_urdf(tmp_path) if name == "slider" else None)
    path = export_urdf(model, tmp_path / f"{name}_identified.urdf")
    loaded = load_urdf(path)
    assert isinstance(loaded, PhysicalModel) and loaded.joint_names == model.joint_names
    q, qd, qdd = model.robot.random_states(40, np.random.default_rng(1))
    assert rel(loaded.inverse_dynamics(q, qd, qdd), model.inverse_dynamics(q, qd, qdd)) < LOAD_TOL
    assert rel(loaded.mass_matrix(q), model.mass_matrix(q)) < LOAD_TOL  # armature included
    assert rel(loaded.gravity(q), model.gravity(q)) < LOAD_TOL  # planar2: gravity along -y from the sidecar
    for k, v in model.friction.items():
        assert np.allclose(loaded.friction[k], v, rtol=1e-15, atol=0), k
    # the loaded model saves and loads like any model (robots with the default gravity only: the model file's
    # robot spec carries the gravity, but PhysicalModel.from_dict does not pass it to load_robot yet)
    if np.allclose(model.robot.gravity_vector, [0, 0, -9.81]):
        again = mfid.load_model(loaded.save(tmp_path / "loaded.json"))
        assert rel(again.inverse_dynamics(q, qd, qdd), model.inverse_dynamics(q, qd, qdd)) < LOAD_TOL


def test_load_urdf_keeps_the_validity_region(tmp_path):
    model = physical_model("planar2")
    model.validity = mfid.models.ValidityRegion.from_states(np.random.default_rng(2).uniform(-0.1, 0.1, (50, 2)))
    loaded = load_urdf(export_urdf(model, tmp_path / "p.urdf"))
    with pytest.warns(mfid.models.ExtrapolationWarning):
        loaded.gravity(np.array([2.0, 2.0]))


def test_files_are_staged_with_the_umask_and_nothing_else_is_left(tmp_path):
    old = os.umask(0o022)
    try:
        path = export_model(physical_model("ur5"), tmp_path / "ur5.urdf", "urdf")
    finally:
        os.umask(old)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ur5.urdf", "ur5.urdf.friction.json"]
    for p in (path, friction_sidecar_path(path)):
        assert p.stat().st_mode & 0o777 == 0o644


def test_sidecar_is_renamed_into_place_before_the_urdf(tmp_path, monkeypatch):
    import mfid.io.files as files

    renamed, real = [], files.os.replace
    monkeypatch.setattr(files.os, "replace", lambda src, dst: (renamed.append(Path(dst).name), real(src, dst)))
    export_urdf(physical_model("planar2"), tmp_path / "p.urdf")
    assert renamed == ["p.urdf.friction.json", "p.urdf"]


def test_failure_while_writing_leaves_nothing(tmp_path, monkeypatch):
    real = Path.write_text

    def failing(self, text, *args, **kwargs):
        if self.name.startswith(".p.urdf.") and "friction" not in self.name:
            raise OSError(28, "No space left on device", str(self))
        return real(self, text, *args, **kwargs)

    monkeypatch.setattr(Path, "write_text", failing)
    with pytest.raises(mfid.ModelError, match="No space left"):
        export_urdf(physical_model("planar2"), tmp_path / "p.urdf")
    assert list(tmp_path.iterdir()) == []


def test_directory_target_is_refused_without_an_orphan_sidecar(tmp_path):
    folder = tmp_path / "out.urdf"
    folder.mkdir()
    with pytest.raises(mfid.ModelError, match="is a directory"):
        export_urdf(physical_model("planar2"), folder)
    assert list(tmp_path.iterdir()) == [folder] and list(folder.iterdir()) == []
    with pytest.raises(mfid.ModelError, match="does not exist"):
        export_urdf(physical_model("planar2"), tmp_path / "missing" / "p.urdf")


def test_the_models_own_source_urdf_is_not_overwritten(tmp_path):
    src = tmp_path / "ur5.urdf"
    shutil.copy(mfid.load_robot("ur5").source, src)
    before = src.read_bytes()
    model = physical_model("ur5", robot=mfid.load_robot(str(src), end_effector="tool0"))
    for fmt in ("urdf", "mjcf", "c", "json"):
        with pytest.raises(mfid.ModelError, match="URDF this model's robot was read from"):
            export_model(model, tmp_path / "." / "ur5.urdf", fmt)
    assert src.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["ur5.urdf"]


def test_only_consistent_physical_models_export_to_urdf(tmp_path):
    with pytest.raises(mfid.ModelError, match="only physical models"):
        export_urdf(dynamics_informed_model("linear"), tmp_path / "x.urdf")
    model = physical_model("planar2")
    bad = PhysicalModel(model.robot, model.parameters * np.r_[np.full(10, -1.0), np.ones(model.parameters.size - 10)],
                        model.parameter_names)  # link 1 with negative mass
    with pytest.raises(mfid.ModelError, match="links 1 have no physical inertia"):
        export_urdf(bad, tmp_path / "x.urdf")
    assert list(tmp_path.iterdir()) == []


def test_load_urdf_bad_sidecars(tmp_path):
    path = export_urdf(physical_model("planar2"), tmp_path / "p.urdf")
    side = friction_sidecar_path(path)
    text = side.read_text()
    side.write_text(text.replace('"joint2"', '"elbow"'))
    with pytest.raises(mfid.ModelError, match="belongs to another URDF"):
        load_urdf(path)
    side.write_text("[1, 2]")
    with pytest.raises(mfid.ModelError, match="holds a JSON object"):
        load_urdf(path)
    side.unlink()
    with pytest.raises(mfid.ModelError, match="friction sidecar not found"):
        load_urdf(path)
    # the URDF edited after export: its <dynamics> no longer match the sidecar
    path = export_urdf(physical_model("planar2"), tmp_path / "q.urdf")
    fv = load_friction_sidecar(path)["fv"]
    path.write_text(path.read_text().replace(f'damping="{float(fv[0])!r}"', 'damping="7.0"'))
    with pytest.raises(mfid.ModelError, match="disagrees with the sidecar"):
        load_urdf(path)
