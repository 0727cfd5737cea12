"""A user's own scenes: a ROS map_server map of a hand-made room loads into the expected
boxes, a JSON of boxes and the project's .npz load, bad maps get the named errors, and
PointNav samples episodes in them as in the shipped splits."""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

from legnav_jax import robots
from legnav_jax.scenes import dataset, io, user_maps
from legnav_jax.scenes.layout import Layout

RES = 0.05


def _room(width=80, height=60, door=(30, 44)):
    """[H, W] occupancy of a 4 x 3 m room (walls 2 cells thick), an inner wall at
    x = 2 m from y = 0 to the top with a doorway at rows ``door``, and unknown outside."""
    occ = np.full((height + 20, width + 20), 205, np.uint8)  # unknown border, as SLAM leaves
    occ[10 : 10 + height, 10 : 10 + width] = 254  # free
    room = occ[10 : 10 + height, 10 : 10 + width]
    room[:2], room[-2:], room[:, :2], room[:, -2:] = 0, 0, 0, 0
    room[:, 40:42] = 0
    room[door[0] : door[1], 40:42] = 254
    return np.flipud(occ)  # image rows run top-down: row 0 is the map's top


def _write_ros(tmp_path, occupancy, **meta):
    Image.fromarray(occupancy).save(tmp_path / "room.pgm")
    fields = {
        "image": "room.pgm",
        "resolution": RES,
        "origin": [-1.0, 2.0, 0.0],
        "negate": 0,
        "occupied_thresh": 0.65,
        "free_thresh": 0.196,
        **meta,
    }
    (tmp_path / "room.yaml").write_text("\n".join(f"{k}: {v}" for k, v in fields.items()))
    return tmp_path / "room.yaml"


def test_a_ros_map_of_a_room_loads_into_its_walls(tmp_path):
    (layout,) = user_maps.load(_write_ros(tmp_path, _room()))
    # Cropped to the free space (4 m - 2 walls... the room's interior plus its walls,
    # which bound the free cells) in a ring of one cell.
    assert layout.extent == pytest.approx((4.0 - 4 * RES + 2 * RES, 3.0 - 4 * RES + 2 * RES))
    occupied = np.zeros((58, 78), bool)  # rebuild the grid the boxes cover
    assert np.all(layout.boxes[:, 4:] == 0.0)  # axis-aligned boxes
    for x0, y0, x1, y1 in layout.boxes[:, :4] / RES:
        occupied[round(y0) : round(y1), round(x0) : round(x1)] = True
    expected = np.ones((58, 78), bool)
    expected[1:-1, 1:-1] = False
    expected[:, 39:41] = True  # the inner wall, shifted by the crop (room col 40 -> 39)
    expected[29:43, 39:41] = False  # its doorway (room rows 30-43 -> 29-42)
    np.testing.assert_array_equal(occupied, expected)
    assert len(layout.boxes) <= 8  # merged runs, not cells


def test_merge_cells_covers_exactly_the_occupied_cells():
    rng = np.random.default_rng(0)
    cells = rng.random((30, 40)) < 0.3
    boxes = user_maps.merge_cells(cells)
    cover = np.zeros_like(cells, int)
    for c0, r0, c1, r1 in boxes:
        cover[r0:r1, c0:c1] += 1
    np.testing.assert_array_equal(cover, cells.astype(int))  # no overlaps, no gaps


def test_json_and_npz_scenes_load(tmp_path):
    scenes = {"scenes": [{"extent": [4, 3], "boxes": [[0, 0, 4, 0.1], [2, 0, 2.1, 2]]}]}
    (tmp_path / "a.json").write_text(json.dumps(scenes))
    (layout,) = user_maps.load(tmp_path / "a.json")
    np.testing.assert_allclose(layout.boxes[:, :4], scenes["scenes"][0]["boxes"])
    assert np.all(layout.boxes[:, 4:] == 0.0)
    io.save_scenes(tmp_path / "b.npz", [Layout(np.array([[1, 1, 2, 2]]), (4.0, 4.0), 7)])
    both = user_maps.load(tmp_path)  # the folder: a.json, then b.npz
    assert [len(s.boxes) for s in both] == [2, 1]


@pytest.mark.parametrize(
    ("change", "message"),
    [
        ({"resolution": 0.5}, "resolution 0.5"),
        ({"origin": [0.0, 0.0, 0.3]}, "has a yaw"),
        ({"image": "missing.pgm"}, "does not exist"),
        ({"free_thresh": 0.9}, "free_thresh < occupied_thresh"),
    ],
)
def test_bad_ros_maps_get_named_errors(tmp_path, change, message):
    with pytest.raises(ValueError, match=message):
        user_maps.load(_write_ros(tmp_path, _room(), **change))


def test_too_large_or_too_cluttered_maps_get_named_errors(tmp_path):
    big = np.full((40, 400), 254, np.uint8)  # 20 m long at 5 cm
    with pytest.raises(ValueError, match="at most 12.8 m"):
        user_maps.load(_write_ros(tmp_path, big))
    speckle = np.full((60, 60), 254, np.uint8)
    speckle[::4, ::4] = 0  # 225 isolated occupied cells
    with pytest.raises(ValueError, match="more than the 48"):
        user_maps.load(_write_ros(tmp_path, speckle))
    with pytest.raises(ValueError, match="unknown format"):
        user_maps.load(tmp_path / "room.pgm")


def test_episodes_are_sampled_in_a_ros_map_and_a_closed_room_is_refused(tmp_path):
    robot = robots.load("a1")
    path = _write_ros(tmp_path, _room())
    bank, episodes = dataset.load_split("val", robot, scenes=path)
    assert bank.num_scenes == 1 and episodes.start.shape[0] == 10
    start = np.asarray(episodes.start)
    assert (start[:, :2] > 0.1).all() and (start[:, 0] < 3.9).all() and (start[:, 1] < 2.9).all()
    assert (np.asarray(episodes.start_geodesic) > 0).all()
    tiny = tmp_path / "tiny"
    tiny.mkdir()
    closet = np.zeros((20, 20), np.uint8)
    closet[8:12, 8:12] = 254  # a 20 cm closet: A1 (0.3 m wide) fits nowhere
    with pytest.raises(ValueError, match="no reachable episodes for a1"):
        dataset.load_split("val", robot, scenes=_write_ros(tiny, closet))


def test_pointnav_and_the_train_flags_take_a_users_scenes(tmp_path):
    from legnav_jax import train
    from legnav_jax.tasks.pointnav import PointNavConfig, make_env

    path = _write_ros(tmp_path, _room())
    env, params = make_env(PointNavConfig(robot="a1", scenes=str(path), split="val"))
    assert env.num_episodes(params) == 10
    assert params.scenes.num_scenes == 1
    args = train._parser().parse_args(["--robot", "a1", "--scenes", str(path), "--preset", "none"])
    assert train.config_from_args(args).scenes == str(path)
