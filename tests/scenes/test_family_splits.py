"""``--scenes families:a,b``: a split of generated layout families, round-robin, with
named errors."""

from __future__ import annotations

import numpy as np
import pytest

from legnav_jax.scenes import dataset, families

A, B = tuple(families.FAMILIES)[1:3]


def test_family_splits_interleave_and_never_share_a_scene():
    mixed = dataset.family_split([A, B], "val", 4)
    alone = families.family_split(A, "val", 2)
    assert [lay.seed for lay in mixed[0::2]] == [lay.seed for lay in alone]
    np.testing.assert_array_equal(mixed[2].boxes, alone[1].boxes)
    train = dataset.family_split([A, B], "train", 4)
    assert not {lay.seed for lay in train} & {lay.seed for lay in mixed}


def test_family_scene_values_are_parsed_and_checked():
    assert dataset.family_names(f"families:{A}, {B}") == [A, B]
    assert dataset.family_names("some/scenes.npz") is None and dataset.family_names(None) is None
    with pytest.raises(ValueError, match="unknown: \\['castles'\\]"):
        dataset.family_names(f"families:{A},castles")
    with pytest.raises(ValueError, match="one or more layout families"):
        dataset.family_names("families:")
    with pytest.raises(ValueError, match="twice"):
        dataset.family_names(f"families:{A},{A}")
