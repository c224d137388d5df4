"""The CLI's choices come from the registries; the friction vocabulary; the typed results round-trip."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mfid.cli import build_parser
from mfid.cli.output import print_json as _print_json
from mfid.errors import ModelError
from mfid.export import FORMATS
from mfid.identification import METHODS, FitInfo, identify, method_names
from mfid.io import Dataset
from mfid.regressors.friction import DEFAULT_FRICTION, DEFAULT_FRICTION_SPEC, parse_friction
from mfid.signals import QDD_CUTOFF_HZ
from mfid.simulation import CONTROLLERS


def _option(parser, command, dest):
    sub = next(a for a in parser._actions if a.dest == "command").choices[command]
    return next(a for a in sub._actions if a.dest == dest)


def test_cli_choices_are_the_registries():
    parser = build_parser()
    assert _option(parser, "identify", "method").choices == list(METHODS)
    assert _option(parser, "collect", "controller").choices == CONTROLLERS
    assert _option(parser, "export", "format").choices == list(FORMATS)
    assert _option(parser, "identify", "friction").default == DEFAULT_FRICTION_SPEC
    assert _option(parser, "validate", "qdd_cutoff").default == QDD_CUTOFF_HZ
    assert set(method_names(needs_robot=True)) == {"ols", "wls", "physical", "iv", "didim", "payload"}


def test_parser_for_one_command_builds_only_its_arguments():
    parser = build_parser("inspect")
    args = parser.parse_args(["inspect", "log.csv", "--json"])
    assert args.dataset == "log.csv" and args.json
    with pytest.raises(StopIteration):
        _option(parser, "identify", "method")


def test_parse_friction():
    assert parse_friction(DEFAULT_FRICTION_SPEC) == (DEFAULT_FRICTION, False)
    assert parse_friction("offset, viscous,armature") == (("viscous", "offset"), True)
    assert parse_friction("none") == ((), False) and parse_friction(None) == ((), False)
    with pytest.raises(ModelError, match=r"unknown friction block\(s\) \['stiction'\]"):
        parse_friction("viscous,stiction")


def test_json_output_is_standard(capsys):
    _print_json({"nees": float("nan"), "v": np.array([1.0, np.inf]), "k": np.int64(3)})
    assert json.loads(capsys.readouterr().out) == {"nees": None, "v": [1.0, None], "k": 3}


def test_fit_info_round_trip():
    """model.info (the file's flat dict) <-> FitInfo loses nothing, for an RLS and a batch fit."""
    rng = np.random.default_rng(0)
    N = 400
    q, qd, qdd = (rng.standard_normal((N, 2)) for _ in range(3))
    tau = 2.0 * qdd + 0.5 * qd + rng.standard_normal((N, 2)) * 1e-3
    ds = Dataset.from_arrays(t=np.arange(N) * 1e-3, q=q, qd=qd, qdd=qdd, tau=tau)
    for method in ("rls", "batch"):
        model = identify(ds, method)
        info = FitInfo.from_dict(model.info)
        assert info.to_dict() == model.info
        assert info.extra == {}
        assert (info.rls is not None) == (method == "rls") and (info.batch is not None) == (method == "batch")
        assert info.status == ("solved" if method == "rls" else info.batch.status)


def test_closed_loop_methods_are_registered_without_loading_the_simulator():
    """The registry names iv and didim (the same tuple as mfid.identification.closed_loop) and importing the
    registry does not import the simulator (closed_loop is imported when a closed-loop fit runs)."""
    import subprocess
    import sys

    from mfid.identification import CLOSED_LOOP_METHODS
    from mfid.identification import closed_loop

    assert tuple(closed_loop.CLOSED_LOOP_METHODS) == CLOSED_LOOP_METHODS
    assert {m for m in CLOSED_LOOP_METHODS} <= set(METHODS)
    code = "import sys, mfid.identification; assert 'mfid.simulation' not in sys.modules, 'simulator loaded'"
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
