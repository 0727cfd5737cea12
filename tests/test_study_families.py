"""``python -m legnav_jax.study families``: the leave-one-family-out cells are the
trainings and evaluations it says (each family held out once, the oracle on the same
episodes), resumable and cut by a deadline; the summary's ratios follow from the cells;
and a tiny real study runs end to end on the CPU."""

from __future__ import annotations

import json
import re
import time

import pytest

from legnav_jax.scenes.families import FAMILIES
from legnav_jax.study import __main__ as study_main
from legnav_jax.study import generalise

NAMES = tuple(FAMILIES)[:3]
OPTIONS = generalise.FamilyStudyOptions(
    robot="spot", families=NAMES, held_out=NAMES, budget=1000, preset="cpu", eval_scenes=2
)
# success of (training set, evaluation target) by seed; the oracle's by family
SUCCESS = {NAMES[0]: 0.5, NAMES[1]: 0.9, NAMES[2]: 0.7, "indist": 0.95}
ORACLE = {NAMES[0]: 1.0, NAMES[1]: 0.92, NAMES[2]: 0.8}


def _flag(flags, name):
    return flags[flags.index(name) + 1]


class Fake:
    """Training and evaluation stand-ins that record their calls."""

    def __init__(self, digest="same"):
        self.calls = []
        self.digest = digest  # the policy digest of every training

    def train(self, flags, run, total_steps, max_seconds):
        self.calls.append(("train", run.name, _flag(flags, "--scenes")))
        (run / "checkpoints" / "10").mkdir(parents=True, exist_ok=True)
        return {"flags": flags, "iteration": 10, "steps": total_steps, "training_seconds": 1.0,
                "policy_digest": self.digest}  # fmt: skip

    def eval(self, flags):
        scenes = _flag(flags, "--scenes")
        if "--planner" in flags:
            self.calls.append(("oracle", scenes))
            success = ORACLE[scenes.removeprefix("families:")]
        else:
            run = _flag(flags, "--checkpoint").split("/")[-1]
            self.calls.append(("eval", run, scenes))
            train_set, seed = re.match(r"^(.+)_s(\d+)$", run).groups()
            target = scenes.removeprefix("families:")
            target = target if target in SUCCESS else "indist"
            success = SUCCESS[target] - 0.1 * int(seed) * train_set.startswith("without")
        metric = {"mean": success, "ci95": [success, success]}
        return {"metrics": {"success": metric, "spl": metric, "collisions": metric}}


def _run(out, fake, **kw):
    return generalise.run_study(
        out, [0, 1], OPTIONS, log=lambda _: None, train_fn=fake.train, eval_fn=fake.eval, **kw
    )


def test_each_family_is_held_out_once_and_evaluated_beside_its_oracle(tmp_path):
    sets = OPTIONS.training_sets()
    a, b, c = NAMES
    assert sets[f"without_{a}"] == (b, c) and sets["all"] == NAMES
    assert ("rooms" in NAMES) == ("rooms" in sets)
    none = generalise.FamilyStudyOptions(families=NAMES, held_out=NAMES[:1], baselines=())
    assert list(none.training_sets()) == [f"without_{a}"]
    assert OPTIONS.eval_targets(f"without_{b}") == {
        b: f"families:{b}",
        "indist": f"families:{a},{c}",
    }
    fake = Fake()
    ran = _run(tmp_path, fake)
    oracles = [c for c in fake.calls if c[0] == "oracle"]
    assert oracles == [("oracle", f"families:{f}") for f in NAMES]  # once each, first
    trains = [c for c in fake.calls if c[0] == "train"]
    assert len(trains) == 2 * len(sets)
    assert ("train", f"without_{a}_s1", f"families:{b},{c}") in trains
    # Every policy's evaluations follow its own training.
    for i, call in enumerate(fake.calls):
        if call[0] == "eval":
            assert any(t[0] == "train" and t[1] == call[1] for t in fake.calls[:i])
    assert ran == len(fake.calls)
    again = Fake()
    assert _run(tmp_path, again) == 0 and again.calls == []


def test_deadline_stops_between_cells_and_the_next_call_goes_on(tmp_path):
    fake = Fake()
    assert _run(tmp_path, fake, deadline=time.monotonic() - 1) == 0
    assert fake.calls == []
    # Time for the oracles but not for a training run of at least an hour.
    assert _run(tmp_path, fake, deadline=time.monotonic() + 60, min_train_seconds=3600) == 3
    assert [c[0] for c in fake.calls] == ["oracle"] * 3
    assert _run(tmp_path, fake) > 0
    # A checkpoint that did not travel back is trained again for its pending evals.
    for path in tmp_path.glob(f"eval__without_{NAMES[0]}__s0__*.json"):
        path.unlink()
    import shutil

    shutil.rmtree(tmp_path / "runs" / f"without_{NAMES[0]}_s0")
    again = Fake()
    _run(tmp_path, again)
    assert [c[0] for c in again.calls] == ["train", "eval", "eval"]
    # Trained again to another policy, with one of its two evaluations pending: the done
    # one moves to superseded/ and both run again.
    cells = sorted(tmp_path.glob(f"eval__without_{NAMES[0]}__s0__*.json"))
    cells[0].unlink()
    shutil.rmtree(tmp_path / "runs" / f"without_{NAMES[0]}_s0")
    other = Fake(digest="other")
    _run(tmp_path, other)
    assert [c[0] for c in other.calls] == ["train", "eval", "eval"]
    assert [p.name for p in (tmp_path / "superseded").iterdir()] == [cells[1].name]
    assert json.loads(cells[1].read_text())["policy_digest"] == "other"


def test_summary_ratios_and_goal_follow_from_the_cells(tmp_path):
    _run(tmp_path, Fake())
    summary = generalise.write_summary(tmp_path)
    rows = {r["family"]: r for r in summary["rows"]}
    a, b, _ = NAMES
    # held out: seeds 0 and 1 score SUCCESS and SUCCESS - 0.1
    assert rows[a]["held_out_success"]["mean"] == pytest.approx(0.45)
    assert rows[a]["ratio_to_oracle"] == pytest.approx(0.45 / 1.0)
    assert rows[a]["meets_goal"] is False
    assert rows[b]["ratio_to_oracle"] == pytest.approx(0.85 / 0.92)
    assert rows[a]["all_families_success"]["mean"] == pytest.approx(0.5)
    assert rows[a]["indist_success"]["mean"] == pytest.approx(0.9)
    assert rows[a]["held_out_success"]["ci95"] is not None
    text = (tmp_path / "table.txt").read_text()
    assert f"{a:<10}" in text and "45.0" in text and (tmp_path / "families.png").exists()


def test_command_line_refuses_bad_input(tmp_path):
    with pytest.raises(SystemExit, match="layout families"):
        study_main.main(["families", "--out", str(tmp_path), "--families", "rooms,castles"])
    with pytest.raises(SystemExit, match="must be among"):
        study_main.main(
            [
                "families",
                "--out",
                str(tmp_path),
                "--families",
                ",".join(NAMES[:2]),
                "--held-out",
                NAMES[2],
            ]
        )
    with pytest.raises(SystemExit, match="at least two"):
        study_main.main(["families", "--out", str(tmp_path), "--families", NAMES[0]])
    assert not list(tmp_path.iterdir())


@pytest.mark.slow
def test_a_tiny_real_study_trains_evaluates_and_summarizes(tmp_path):
    """Two families, one held out, one seed, a one-scene training set, no baselines."""
    a, b = NAMES[:2]
    argv = [
        "families",
        "--out",
        str(tmp_path),
        "--families",
        f"{a},{b}",
        "--held-out",
        a,
        "--train-seeds",
        "1",
        "--budget",
        "128",
        "--preset",
        "cpu",
        "--train-args",
        "--num-envs 8 --rollout-length 8 --num-epochs 2 --core-size 16 --num-scenes 1",
        "--eval-scenes",
        "1",
        "--baselines",
        "",
    ]
    study_main.main(argv)
    summary = json.loads((tmp_path / "summary.json").read_text())
    (row,) = summary["rows"]
    assert row["family"] == a and 0.0 <= row["held_out_success"]["mean"] <= 1.0
    assert row["oracle_success"] > 0.5  # the oracle solves a family's val episodes
    trained = json.loads((tmp_path / f"train__without_{a}__s0.json").read_text())
    assert trained["config"]["scenes"] == f"families:{b}" and trained["steps"] == 128
    report = json.loads((tmp_path / f"eval__without_{a}__s0__{a}.json").read_text())
    assert report["evaluated_in"]["scenes"] == f"families:{a}"
