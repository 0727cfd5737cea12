"""The command line: synth -> analyze -> report files, bases, and bad input."""

import json

import pytest

from legnav_jax import actuation
from legnav_jax.discrepancy import EffectSpec, ExtendedModel
from legnav_jax.discrepancy.__main__ import main


@pytest.fixture(scope="module")
def analysed(tmp_path_factory):
    """A synthetic log with a hidden latency on vx and its analysis."""
    d = tmp_path_factory.mktemp("cli")
    log = d / "log.csv"
    assert (
        main(
            [
                "synth",
                "--effect",
                "latency:vx:steps=2",
                "--out",
                str(log),
                "--seed",
                "3",
                "--episodes",
                "14",
                "--steps",
                "40",
                "--base",
                "coupled",
            ]
        )
        == 0
    )
    assert main(["analyze", str(log), "--out", str(d / "rep"), "--base", "coupled"]) == 0
    return d


def test_report_files_and_keys(analysed):
    rep = analysed / "rep"
    names = {p.name for p in rep.iterdir()}
    assert {
        "report.json",
        "report.md",
        "model.json",
        "residual_vs_command.png",
        "residual_qq.png",
        "residual_lag_corr.png",
    } <= names
    report = json.loads((rep / "report.json").read_text())
    assert [(e["name"], e["axis"]) for e in report["effects"]] == [("latency", "vx")]
    assert report["effects"][0]["params"]["steps"] == 2
    assert set(report["effects"][0]) == {"name", "axis", "params", "evidence"}
    h = report["heldout"]
    for key in (
        "base_nll",
        "extended_nll",
        "base_rmse",
        "extended_rmse",
        "base_pose_error_m",
        "extended_pose_error_m",
    ):
        assert isinstance(h[key], float)
    assert h["extended_nll"] < h["base_nll"] and h["extended_rmse"] < h["base_rmse"]
    assert "latency" in (rep / "report.md").read_text()
    assert not [p for p in analysed.iterdir() if p.name.startswith(".")]  # no temp folders
    model = actuation.load(rep / "model.json")
    assert isinstance(model, ExtendedModel) and model.vx.delay == 2
    assert actuation.load(rep / "report.json") == model


def test_extended_model_as_base_leaves_nothing_to_find(analysed, capsys):
    out = analysed / "again"
    assert (
        main(
            [
                "analyze",
                str(analysed / "log.csv"),
                "--out",
                str(out),
                "--base",
                str(analysed / "rep" / "model.json"),
            ]
        )
        == 0
    )
    assert json.loads((out / "report.json").read_text())["effects"] == []


def test_bad_input_leaves_no_report(tmp_path, capsys):
    bad = tmp_path / "bad.csv"
    bad.write_text("episode,t,cmd_vx,cmd_vy,cmd_wz,vx,vy\n0,0,0,0,0,0,0\n")
    out = tmp_path / "rep"
    assert main(["analyze", str(bad), "--out", str(out)]) == 2
    assert "lacks columns ['wz']" in capsys.readouterr().err
    assert not out.exists() and list(tmp_path.iterdir()) == [bad]
    assert main(["analyze", str(bad), "--out", str(out), "--base", "nope"]) == 2


def test_bad_effect_specs():
    for text in ("wobble", "bias:vz", "lag:vx:beta=0.3", "bias:vx:offset=abc"):
        with pytest.raises(ValueError, match="bad effect"):
            EffectSpec.parse(text)
    spec = EffectSpec.parse("coupling:vy:wz=0.2,abs_vx=-0.1")
    assert spec.axis == 1 and spec.params == {"wz": 0.2, "abs_vx": -0.1}
    assert EffectSpec.parse("saturation").params == {"limit": 0.3}
