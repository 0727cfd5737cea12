"""``python -m legnav_jax.study knobs``: families studies side by side, each named by the
train flags its runs really had, with the numbers of its own cells."""

from __future__ import annotations

import pytest

from legnav_jax.study import __main__ as study_main
from legnav_jax.study import cells, knobs

BASE = ["--robot", "spot", "--preset", "auto", "--seed", "0", "--print-every", "50"]


def _study(folder, extra, held, indist, oracle, speed, budget=30_000_000):
    """Cells of a study holding out 'maze' with 2 seeds: held-out success ``held[s]``."""
    for seed in (0, 1):
        flags = [*BASE, "--scenes", "families:rooms,loop", *extra]
        flags[flags.index("--seed") + 1] = str(seed)
        cells.write_json(
            cells.cell_path(folder, f"train__without_maze__s{seed}"),
            {
                "flags": flags,
                "iteration": 5,
                "steps": budget,
                "steps_per_second": speed[seed],
                "config": {"total_steps": budget, "seed": seed},
            },
        )
        for target, value in (("maze", held[seed]), ("indist", indist)):
            metric = {"mean": value, "ci95": None}
            cells.write_json(
                cells.cell_path(folder, f"eval__without_maze__s{seed}__{target}"),
                {"metrics": {"success": metric, "spl": metric, "collisions": metric}},
            )
    metric = {"mean": oracle, "ci95": None}
    cells.write_json(
        cells.cell_path(folder, "oracle__maze"),
        {"metrics": {"success": metric, "spl": metric, "collisions": metric}},
    )


def test_knobs_are_named_by_their_flags_and_keep_their_numbers(tmp_path, capsys):
    base, wide = tmp_path / "base", tmp_path / "wide"
    _study(base, [], held=(0.3, 0.5), indist=0.9, oracle=0.8, speed=(1e6, 1.2e6))
    wide_flags = ["--depth", "64x48"]
    _study(wide, wide_flags, held=(0.7, 0.74), indist=0.95, oracle=0.8, speed=(5e5, 5e5))
    comparison = knobs.compare([base, wide])
    labels = [s["label"] for s in comparison["studies"]]
    assert labels == ["default @ 30M, 2 seeds", "--depth 64x48 @ 30M, 2 seeds"]
    assert comparison["families"] == ["maze"]
    first, second = comparison["studies"]
    assert first["rows"]["maze"]["held_out_success"]["mean"] == pytest.approx(0.4)
    assert first["rows"]["maze"]["ratio_to_oracle"] == pytest.approx(0.5)
    assert second["rows"]["maze"]["ratio_to_oracle"] == pytest.approx(0.72 / 0.8)
    assert first["steps_per_second"]["mean"] == pytest.approx(1.1e6)
    text = knobs.table(comparison)
    assert "(0.50)" in text and "(0.90)" in text and "1.10M" in text and "80.0" in text

    out = tmp_path / "cmp"
    study_main.main(["knobs", "--out", str(out), str(base), str(wide)])
    assert (out / "knobs.json").exists() and (out / "knobs.png").stat().st_size > 0
    assert (out / "knobs.txt").read_text().strip() == text
    assert "default @ 30M, 2 seeds" in capsys.readouterr().out


def test_a_folder_of_mixed_knobs_or_no_runs_is_refused(tmp_path):
    mixed = tmp_path / "mixed"
    _study(mixed, [], held=(0.3, 0.5), indist=0.9, oracle=0.8, speed=(1.0, 1.0))
    _study(tmp_path / "other", ["--encoder", "resnet"], (0.3, 0.5), 0.9, 0.8, (1.0, 1.0))
    (tmp_path / "other" / "train__without_maze__s1.json").rename(
        mixed / "train__without_maze__s1.json"
    )
    with pytest.raises(ValueError, match="different knobs"):
        knobs.read_study(mixed)
    with pytest.raises(ValueError, match="no train__"):
        knobs.read_study(tmp_path / "empty")
    _study(tmp_path / "a", [], (0.3, 0.5), 0.9, 0.8, (1.0, 1.0))
    with pytest.raises(ValueError, match="same knob and budget"):
        knobs.compare([tmp_path / "a", tmp_path / "a"])


def test_train_args_the_train_command_would_refuse_are_named_before_any_cell():
    from legnav_jax.study import generalise

    generalise.check_train_args(["--depth", "64x48", "--encoder", "resnet"])
    with pytest.raises(ValueError, match="not flags of python -m legnav_jax.train"):
        generalise.check_train_args(["--depth-width", "64"])
    with pytest.raises(ValueError, match="the study sets these itself"):
        generalise.check_train_args(["--seed", "3"])
