"""export_model: formats, the refusal of models a controller should not use, and the public names."""

import re

import numpy as np
import pytest

import mfid
import mfid.export
from _export_models import dynamics_informed_model, physical_model
from mfid.export import FORMATS, export_model
from mfid.models import DynamicsInformedModel, PhysicalModel


def test_public_names():
    for name in ("export_model", "export_urdf", "export_mjcf", "export_c", "export_json", "load_urdf",
                 "friction_sidecar_path", "load_friction_sidecar", "FORMATS"):
        assert name in mfid.export.__all__ and hasattr(mfid.export, name)
    assert set(FORMATS) == {"json", "urdf", "mjcf", "c"}
    assert all(isinstance(v, str) and "\n" not in v for v in FORMATS.values())


def test_unknown_format(tmp_path):
    with pytest.raises(mfid.ModelError, match="unknown export format 'sdf': expected one of json, urdf, mjcf, c"):
        export_model(physical_model("planar2"), tmp_path / "x", "sdf")


def _with_nan_physical():
    m = physical_model("planar2")
    p = m.parameters.copy()
    p[3] = np.nan
    return PhysicalModel(m.robot, p, m.parameter_names)


def _with_inf_dynamics_informed():
    m = dynamics_informed_model("linear", n=2)
    theta = m.theta.copy()
    theta[-1] = np.inf
    return DynamicsInformedModel(m.regressor, theta)


@pytest.mark.parametrize("make, fmt, what", [(_with_nan_physical, "urdf", "link1.mc_z"),
                                             (_with_inf_dynamics_informed, "c", "coulomb[2]")])
def test_non_finite_parameters_are_refused_unless_forced(make, fmt, what, tmp_path):
    model = make()
    with pytest.raises(mfid.ModelError, match=rf"1 NaN or infinite parameters \({re.escape(what)}\).*force=True"):
        export_model(model, tmp_path / "m.out", fmt)
    assert list(tmp_path.iterdir()) == []
    # forced: the JSON document stores null, the C header NAN / INFINITY
    doc = export_model(model, tmp_path / "m.json", "json", force=True)
    assert "NaN" not in doc.read_text() and "Infinity" not in doc.read_text()
    if isinstance(model, DynamicsInformedModel):
        assert "INFINITY" in export_model(model, tmp_path / "m.h", "c", force=True).read_text()


def test_massless_physical_model_is_refused_unless_forced(tmp_path):
    m = physical_model("planar2")
    p = m.parameters.copy()
    p[: 10 * m.n] = 0.0
    massless = PhysicalModel(m.robot, p, m.parameter_names)
    with pytest.raises(mfid.ModelError, match="massless.*--force"):
        export_model(massless, tmp_path / "m.h", "c")
    header = export_model(massless, tmp_path / "m.h", "c", force=True)
    assert "#define MFID_N 2" in header.read_text()


def test_dynamics_informed_models_have_no_urdf_or_mjcf(tmp_path):
    model = dynamics_informed_model("poly:2", n=2)
    for fmt in ("urdf", "mjcf"):
        with pytest.raises(mfid.ModelError, match="only physical models"):
            export_model(model, tmp_path / "m.out", fmt)
    assert [p.name for p in (export_model(model, tmp_path / "m.h", "c"),
                             export_model(model, tmp_path / "m.json", "json"))] == ["m.h", "m.json"]
