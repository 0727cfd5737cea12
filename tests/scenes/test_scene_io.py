"""Scene files: round trip, clear errors for bad files; the shipped default set."""

from __future__ import annotations

import numpy as np
import pytest

from legnav_jax.scenes import dataset, io, layout
from legnav_jax.scenes.types import PAD_BOX


@pytest.fixture()
def saved(tmp_path, generated_layouts):
    path = io.save_scenes(tmp_path / "scenes.npz", generated_layouts[:3])
    with np.load(path) as data:
        arrays = {k: data[k] for k in data.files}
    return path, arrays


def test_round_trip(saved, generated_layouts):
    path, arrays = saved
    assert arrays["boxes"].shape == (3, layout.MAX_BOXES, 6)
    loaded = io.load_scenes(path)
    assert len(loaded) == 3
    for a, b in zip(loaded, generated_layouts[:3], strict=True):
        np.testing.assert_array_equal(a.boxes, b.boxes)
        assert a.extent == b.extent and a.seed == b.seed


def _rewrite(path, arrays, **changes):
    data = {**arrays, **changes}
    np.savez(path, **{k: v for k, v in data.items() if v is not None})


def _nan_boxes(arrays):
    boxes = arrays["boxes"].copy()
    boxes[0, 0, 0] = np.nan
    return boxes


def _outside_boxes(arrays):
    boxes = arrays["boxes"].copy()
    boxes[1, 0, 2] = arrays["extent"][1, 0] + 1.0
    return boxes


def _early_padding(arrays):
    boxes = arrays["boxes"].copy()
    boxes[0, 0] = PAD_BOX
    return boxes


@pytest.mark.parametrize(
    "change, message",
    [
        (lambda a: {"extent": None}, "keys are"),
        (lambda a: {"extra": np.zeros(1)}, "keys are"),
        (lambda a: {"version": np.int32(99)}, "format version 99"),
        (lambda a: {"boxes": a["boxes"][:, :10]}, r"boxes must be float32 \[S, 48, 6\]"),
        (lambda a: {"boxes": a["boxes"].astype(np.float64)}, "boxes must be float32"),
        (lambda a: {"extent": a["extent"][:2]}, r"extent must be float32 \[3, 2\]"),
        (lambda a: {"seeds": a["seeds"].astype(np.float32)}, "seeds must be integer"),
        (lambda a: {"boxes": _nan_boxes(a)}, "NaN"),
        (lambda a: {"boxes": _outside_boxes(a)}, "scene 1 has a box outside its extent"),
        (lambda a: {"boxes": _early_padding(a)}, "padding rows before real boxes"),
        (lambda a: {"extent": a["extent"] * 10}, "extent lies outside"),
    ],
)
def test_bad_files_raise_clear_errors(saved, change, message):
    path, arrays = saved
    _rewrite(path, arrays, **change(arrays))
    with pytest.raises(ValueError, match=message) as info:
        io.load_scenes(path)
    assert str(path) in str(info.value)
    assert "python -m legnav_jax.scenes.dataset build" in str(info.value)


def test_missing_and_corrupt_files(tmp_path):
    with pytest.raises(ValueError, match="file not found"):
        io.load_scenes(tmp_path / "nothing.npz")
    junk = tmp_path / "junk.npz"
    junk.write_bytes(b"\x00garbage" * 10)
    with pytest.raises(ValueError, match="not a readable .npz"):
        io.load_scenes(junk)


def test_shipped_files_match_the_generator():
    for split, spec in dataset.SPLITS.items():
        shipped = io.load_scenes(dataset.split_path(split))
        assert len(shipped) == spec.num_scenes
        assert [s.seed for s in shipped] == [spec.first_seed + k for k in range(spec.num_scenes)]
        for a, b in zip(shipped[:2], dataset.generate_split(split, 2), strict=True):
            np.testing.assert_array_equal(a.boxes, b.boxes)
            assert a.extent == b.extent
    seeds = [set(s.seed for s in io.load_scenes(dataset.split_path(k))) for k in dataset.SPLITS]
    assert not (seeds[0] & seeds[1] or seeds[0] & seeds[2] or seeds[1] & seeds[2])
    total = sum(dataset.split_path(k).stat().st_size for k in dataset.SPLITS)
    assert total < 2_000_000


def test_load_split(spot):
    bank, eps = dataset.load_split("val", spot, num_scenes=2)
    assert bank.num_scenes == 2 and bank.num_fields == 20 and eps.num_episodes == 20
    assert len(set(np.asarray(eps.field).tolist())) == 20  # one goal per val episode
    train_bank, train_eps = dataset.load_split("train", spot, num_scenes=1, episodes_per_scene=50)
    assert train_bank.num_fields == 2 and train_eps.num_episodes == 50  # 25 starts per goal
    again, _ = dataset.load_split("val", spot, num_scenes=2)
    np.testing.assert_array_equal(again.geodesic, bank.geodesic)


def test_load_split_bad_input(spot):
    with pytest.raises(ValueError, match="known splits: train, val, test"):
        dataset.load_split("validation", spot)
    with pytest.raises(ValueError, match="num_scenes"):
        dataset.load_split("test", spot, num_scenes=51)
