"""Model files: schema checked before anything is built, safe writes, parameter budget (issue 11)."""

import copy
import itertools
import json
import os

import numpy as np
import pytest

from mfid.errors import ModelError
from mfid.models import DynamicsInformedModel, PhysicalModel, ValidityRegion, load_model, model_from_dict
from mfid.models.budget import check_parameter_budget, parameter_count
from mfid.regressors import DynamicsInformedRegressor
from mfid.regressors.free_coriolis import FreeCoriolisRegressor
from mfid.robots import load_robot

FRICTION = ("fv", "fc", "offset", "armature")


def _di_model(n=2, basis="linear", seed=0):
    reg = DynamicsInformedRegressor(n, basis, coulomb=True)
    theta = np.random.default_rng(seed).standard_normal(reg.p)
    validity = ValidityRegion.from_states(np.random.default_rng(seed).standard_normal((50, n)))
    return DynamicsInformedModel(reg, theta, covariance=np.eye(reg.p), validity=validity,
                                 info={"memory_s": float("inf")})


def _physical_model():
    robot = load_robot("planar2")
    names = [f"pi{k}" for k in range(10 * robot.n)] + [f"{b}[{j + 1}]" for b in FRICTION for j in range(robot.n)]
    params = np.concatenate([robot.inertial_parameters(), np.full(4 * robot.n, 0.1)])
    return PhysicalModel(robot, params, names)


@pytest.fixture(scope="module")
def di_dict():
    return json.loads(json.dumps(_di_model().to_dict(), default=lambda o: None))


def test_round_trip_is_exact(tmp_path):
    for model in (_di_model(), _physical_model()):
        back = load_model(model.save(tmp_path / "m.json"))
        q = np.array([[0.3, -0.2], [1.0, 0.5]])
        np.testing.assert_array_equal(back.inverse_dynamics(q, q, q), model.inverse_dynamics(q, q, q))
    text = (tmp_path / "m.json").read_text()
    assert "NaN" not in text and "Infinity" not in text


def _edit(d, path, value):
    d = copy.deepcopy(d)
    *keys, last = path
    target = d
    for k in keys:
        target = target[k]
    if value is KeyError:
        del target[last]
    else:
        target[last] = value
    return d


DI_CASES = [
    (("schema_version",), "1", r"schema_version = '1' is not supported"),
    (("schema_version",), 99, r"schema_version = 99 is not supported"),
    (("schema_version",), KeyError, r"schema_version = None"),
    (("kind",), "magic", r"unknown model kind 'magic'"),
    (("n",), 5000, r"model key n = 5000; expected an integer from 1 to 64"),
    (("n",), 0, r"model key n = 0"),
    (("n",), True, r"model key n = True"),
    (("n",), 2.5, r"model key n = 2.5"),
    (("joint_names",), ["a"], r"joint_names: expected 2 strings"),
    (("regressor", "n"), 3, r"regressor.n = 3 but n = 2"),
    (("regressor", "kind"), "other", r"regressor.kind = 'other'"),
    (("regressor", "basis"), "fourier:2", r"regressor.basis: unknown basis 'fourier:2'"),
    (("regressor", "basis"), "trig:999", r"regressor.basis: bad basis 'trig:999'"),
    (("regressor", "basis"), 7, r"regressor.basis = 7"),
    (("regressor", "damping"), "yes", r"regressor.damping = 'yes'; expected true or false"),
    (("regressor", "coulomb_width"), 0, r"regressor.coulomb_width = 0; expected a positive"),
    (("parameters", "G", 1), None, r"parameters.G\[1\] is null \(a NaN or infinity when written\)"),
    (("parameters", "G", 0), "1.0", r"parameters.G\[0\] is '1.0'; expected a finite number"),
    (("parameters", "M"), [1.0], r"parameters.M has 1 values; expected 9"),
    (("parameters", "coulomb"), KeyError, r"parameters.coulomb is missing; expected 2 values"),
    (("parameters",), [], r"parameters is list; expected a JSON object"),
    (("covariance",), [[1.0]], r"covariance has 1 rows; expected a 20 x 20"),
    (("validity", "cov"), [[1.0, 2.0]], r"validity.cov has 1 rows; expected a 2 x 2"),
    (("validity", "mean", 0), float("nan"), r"validity.mean\[0\] is nan"),
    (("training",), [1], r"training is list"),
]


@pytest.mark.parametrize("path, value, match", DI_CASES, ids=[".".join(map(str, c[0])) + f"={c[1]!r}" for c in DI_CASES])
def test_malformed_dynamics_informed_files_name_the_key(tmp_path, di_dict, monkeypatch, path, value, match):
    def no_build(*args, **kwargs):
        raise AssertionError("a regressor was built from a malformed file")

    monkeypatch.setattr(DynamicsInformedRegressor, "__init__", no_build)
    file = tmp_path / "bad.json"
    file.write_text(json.dumps(_edit(di_dict, path, value)))
    with pytest.raises(ModelError, match=match) as info:
        load_model(file)
    assert str(file) in str(info.value) and "\n" not in str(info.value)


def test_small_file_claiming_a_huge_model_fails_before_building(tmp_path, di_dict, monkeypatch):
    monkeypatch.setattr(DynamicsInformedRegressor, "__init__", lambda *a, **k: pytest.fail("built"))
    claim = _edit(_edit(_edit(di_dict, ("n",), 30), ("regressor", "n"), 30), ("validity",), None)
    claim["joint_names"] = [f"j{k}" for k in range(30)]
    file = tmp_path / "huge.json"
    file.write_text(json.dumps(claim))
    assert file.stat().st_size < 4000
    with pytest.raises(ModelError, match=r"p = 15840 parameters; its p x p matrix .* needs 2.01 GB"):
        load_model(file)
    with pytest.raises(ModelError, match=r"parameters.M has 9 values; expected 14415"):
        load_model(file, allow_large=True)  # the cap lifted, the sizes still have to match


@pytest.mark.parametrize("edit, match", [
    (lambda d: d["standard_parameters"].__setitem__(3, None), r"standard_parameters\[3\] is null"),
    (lambda d: d.__setitem__("parameter_names", "pi"), r"parameter_names: expected a list of strings"),
    (lambda d: d.__setitem__("robot", {}), r"robot.name = None"),
    (lambda d: d.update(n=3, joint_names=None, validity=None), r"n = 3 but robot 'planar2' has n = 2"),
    (lambda d: d["parameter_names"].__setitem__(-1, "spring[1]"), r"'spring\[1\]' is not a friction parameter"),
    (lambda d: d.__setitem__("coulomb_width", -1), r"coulomb_width = -1; expected a positive"),
    (lambda d: d["base"]["K"][1].__setitem__(2, None), r"base.K\[1\]\[2\] is null"),
    (lambda d: d["base"].__setitem__("base_parameters", [1.0]), r"base.base_parameters has 1 values; expected 3"),
    (lambda d: d["base"].__setitem__("covariance", [[1.0]]), r"base.covariance: expected a 3 x 3"),
    (lambda d: d["base"].__setitem__("rank", 99), r"base.rank = 99; expected an integer from 1 to 28"),
])
def test_malformed_physical_files_name_the_key(edit, match):
    d = json.loads(json.dumps(_physical_model().to_dict()))
    K = np.eye(3, 28)
    d["base"] = {"rank": 3, "K": K.tolist(), "base_parameters": [1.0, 2.0, 3.0], "covariance": np.eye(3).tolist(),
                 "relative_std_percent": [1.0, None, 2.0]}
    model_from_dict(copy.deepcopy(d))  # valid, with a base block (null allowed in the reported std)
    edit(d)
    with pytest.raises(ModelError, match=match):
        model_from_dict(d)


def test_non_finite_parameters_are_never_saved(tmp_path):
    """In memory a failed fit may hold NaN (export refuses it unless forced); a model file never does."""
    reg = DynamicsInformedRegressor(2, "linear")
    theta = np.zeros(reg.p)
    theta[4] = np.nan
    with pytest.raises(ModelError, match=r"parameters.M\[4\] is null \(a NaN or infinity when written\)"):
        DynamicsInformedModel(reg, theta).save(tmp_path / "m.json")
    robot = load_robot("planar2")
    params = robot.inertial_parameters()
    params[0] = np.inf
    with pytest.raises(ModelError, match=r"standard_parameters\[0\] is null"):
        PhysicalModel(robot, params, [f"pi{k}" for k in range(20)]).save(tmp_path / "p.json")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("content", [b"t,q_1,qd_1,tau_1\n0,0,0,0\n", b"<?xml version='1.0'?><robot name='r'/>",
                                     b'{"some": "json"}', b"\x00\xff"], ids=["dataset", "urdf", "json", "binary"])
def test_save_never_overwrites_a_file_that_is_not_a_model(tmp_path, content):
    target = tmp_path / "precious.json"
    target.write_bytes(content)
    with pytest.raises(ModelError, match=r"refusing to overwrite .*precious\.json: it is not an mfid model file"):
        _di_model().save(target)
    assert target.read_bytes() == content
    assert [p.name for p in tmp_path.iterdir()] == ["precious.json"]


def test_save_checks_suffix_folder_and_overwrites_models(tmp_path):
    model = _di_model()
    with pytest.raises(ModelError, match=r"must end in \.json"):
        model.save(tmp_path / "log.csv")
    (tmp_path / "dir.json").mkdir()
    with pytest.raises(ModelError, match=r"it is a folder"):
        model.save(tmp_path / "dir.json")
    with pytest.raises(ModelError, match=r"folder .*missing does not exist"):
        model.save(tmp_path / "missing" / "m.json")
    path = model.save(tmp_path / "m.json")
    _di_model(seed=1).save(path)  # replacing a model of ours is fine
    np.testing.assert_array_equal(load_model(path).theta, _di_model(seed=1).theta)


def test_save_follows_the_umask(tmp_path):
    old = os.umask(0o022)
    try:
        path = _di_model().save(tmp_path / "m.json")
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o644


@pytest.mark.skipif(os.getuid() == 0, reason="root writes into read-only folders")
def test_read_only_folder_is_a_model_error(tmp_path):
    os.chmod(tmp_path, 0o555)
    try:
        with pytest.raises(ModelError, match=r"cannot write .*Permission denied"):
            _di_model().save(tmp_path / "m.json")
    finally:
        os.chmod(tmp_path, 0o755)


@pytest.mark.parametrize("content, match", [(b"\xff\xfe", "not a JSON model file"),
                                            (b"[" * 100000 + b"]" * 100000, "not a JSON model file"),
                                            (b"{}", "schema_version = None")])
def test_unreadable_json_is_a_model_error(tmp_path, content, match):
    file = tmp_path / "m.json"
    file.write_bytes(content)
    with pytest.raises(ModelError, match=match):
        load_model(file)


def test_parameter_count_matches_the_regressors():
    """Closed-form p equals the built regressor's p for every flag combination (n <= 3 here)."""
    for n, basis, flags in itertools.product((1, 3), ("linear", "poly:2", "trig:2"),
                                             itertools.product((False, True), repeat=5)):
        kw = dict(zip(("damping", "stiffness", "coulomb", "offset", "drop_collinear"), flags))
        assert parameter_count(n, basis, **kw) == DynamicsInformedRegressor(n, basis, **kw).p
        assert parameter_count(n, basis, variant="free-c", **kw) == FreeCoriolisRegressor(n, basis, **kw).p


def test_parameter_budget():
    assert parameter_count(30, "linear") == 15810  # the 280 KB, 30-joint CSV of issue 11
    with pytest.raises(ModelError, match=r"rls: p = 15810 parameters; .* 2 GB .* above the cap of 1.07 GB"):
        check_parameter_budget(15810, what="rls", cap=2**30)
    assert check_parameter_budget(15810, cap=2**30, allow_large=True) == 8 * 15810**2
    assert check_parameter_budget(100) == 80000


def test_full_disk_is_a_model_error_and_leaves_nothing(tmp_path, monkeypatch):
    import mfid.models.base as base

    path = _di_model().save(tmp_path / "m.json")
    before = path.read_bytes()

    def full(*args, **kwargs):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(base.Path, "write_text", full)
    with pytest.raises(ModelError, match=r"cannot write .*m\.json: No space left on device"):
        _di_model(seed=3).save(path)
    assert path.read_bytes() == before and [p.name for p in tmp_path.iterdir()] == ["m.json"]


@pytest.mark.parametrize("width", [0.0, -0.02, float("nan"), float("inf")])
def test_physical_model_refuses_a_bad_coulomb_width(width):
    good = _physical_model()
    with pytest.raises(ModelError, match=r"coulomb_width = .*expected a positive finite number of rad/s"):
        PhysicalModel(good.robot, good.parameters, good.parameter_names, coulomb_width=width)
