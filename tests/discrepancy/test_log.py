"""Loading measured logs: the format, round trip, and clear errors naming the rows."""

import numpy as np
import pytest

from legnav_jax.discrepancy import COLUMNS, log_from_arrays, read_log, write_log

HEADER = ",".join(COLUMNS)


def write(tmp_path, rows, header=HEADER):
    path = tmp_path / "log.csv"
    path.write_text("\n".join([header, *rows]) + "\n")
    return path


def rows_of(episode="a", n=4, dt=1.0, wz=0.2, t0=0.0):
    return [f"{episode},{t0 + i * dt},0.3,0.0,{wz},0.29,0.01,{wz * 0.9}" for i in range(n)]


def test_write_then_read_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    cmd = rng.uniform(-0.5, 0.5, (3, 5, 3))
    vel = cmd + 0.01 * rng.standard_normal(cmd.shape)
    mask = np.ones((3, 5), bool)
    mask[1, 3:] = False  # episode 1 ends after 3 steps
    path = write_log(tmp_path / "sub" / "log.csv", cmd, vel, 0.5, mask, ["x", "y", "z"])
    log = read_log(path)
    assert log.episodes == ("x", "y", "z") and log.dt == pytest.approx(0.5)
    np.testing.assert_array_equal(log.mask, mask)
    np.testing.assert_allclose(log.cmd[mask], cmd[mask], atol=1e-5)
    np.testing.assert_allclose(log.vel[mask], vel[mask], atol=1e-5)
    assert log.lines[0, 0] == 2 and log.lines[1, 0] == 7  # header is line 1
    assert not list(path.parent.glob("*.tmp"))


def test_extra_columns_are_ignored(tmp_path):
    rows = [r + ",hello" for r in rows_of()]
    log = read_log(write(tmp_path, rows, HEADER + ",note"))
    assert log.cmd.shape == (1, 4, 3)


def test_missing_column(tmp_path):
    header = HEADER.replace(",cmd_wz", "")
    rows = [",".join(r.split(",")[:4] + r.split(",")[5:]) for r in rows_of()]
    with pytest.raises(ValueError, match=r"lacks columns \['cmd_wz'\]"):
        read_log(write(tmp_path, rows, header))


def test_nan_and_text_name_their_lines(tmp_path):
    rows = rows_of(n=6)
    rows[2] = rows[2].replace("0.29", "nan")
    rows[4] = rows[4].replace("0.29", "fast")
    with pytest.raises(ValueError, match="lines 4, 6"):
        read_log(write(tmp_path, rows))


def test_too_few_rows(tmp_path):
    rows = rows_of("a", 4) + rows_of("b", 1, t0=10)
    with pytest.raises(ValueError, match=r"episode 'b' \(line 6\) has 1 row"):
        read_log(write(tmp_path, rows))


def test_non_uniform_dt_names_the_row(tmp_path):
    rows = rows_of(n=5)
    rows[3] = rows[3].replace("a,3.0,", "a,3.4,", 1)
    with pytest.raises(ValueError, match="non-uniform.*lines 5, 6"):
        read_log(write(tmp_path, rows))


def test_dt_differs_between_episodes(tmp_path):
    rows = rows_of("a", 4, dt=1.0) + rows_of("b", 4, dt=0.5) + rows_of("c", 4, dt=1.0)
    with pytest.raises(ValueError, match=r"episodes \['b'\] have a dt other than 1 s"):
        read_log(write(tmp_path, rows))


def test_split_episode(tmp_path):
    rows = rows_of("a", 3) + rows_of("b", 3) + rows_of("a", 2, t0=3)
    with pytest.raises(ValueError, match="'a' continues at line 8"):
        read_log(write(tmp_path, rows))


def test_degrees_per_second_by_magnitude(tmp_path):
    rows = rows_of(n=4, wz=30.0)  # 30 deg/s, far beyond any legged robot's yaw rate in rad/s
    with pytest.raises(ValueError, match="lines 2, 3.*deg/s"):
        read_log(write(tmp_path, rows))


def test_one_fast_measured_glitch_is_not_a_unit_error(tmp_path):
    rows = rows_of(n=150)
    rows[7] = rows[7].rsplit(",", 1)[0] + ",9.0"
    assert read_log(write(tmp_path, rows)).vel[0, 7, 2] == 9.0


def test_degrees_per_second_by_ratio(tmp_path):
    """cmd_wz in rad/s but wz in deg/s: each row's ratio is about 57.3."""
    rows = [f"a,{i},0.3,0,0.05,0.3,0,{0.05 * 57.3 * (1 + 0.02 * (-1) ** i)}" for i in range(8)]
    with pytest.raises(ValueError, match=r"about 57\..*deg/s"):
        read_log(write(tmp_path, rows))


def test_log_from_arrays_checks_masks_and_values():
    cmd = np.zeros((2, 4, 3))
    mask = np.ones((2, 4), bool)
    mask[1, 1] = False
    with pytest.raises(ValueError, match=r"episodes \[1\] have gaps"):
        log_from_arrays(cmd, cmd, 1.0, mask)
    bad = cmd.copy()
    bad[0, 2, 1] = np.nan
    with pytest.raises(ValueError, match="non-finite"):
        log_from_arrays(cmd, bad, 1.0)
    with pytest.raises(ValueError, match="fewer than 2 steps"):
        log_from_arrays(cmd[:, :1], cmd[:, :1], 1.0)
    log = log_from_arrays(cmd, cmd, 0.5, np.arange(4)[None] < np.array([[4], [2]]))
    assert log.steps == 6 and log.dt == 0.5


def test_a_robot_that_hardly_turns_is_not_a_unit_error(tmp_path):
    """wz about 0.02 * cmd_wz plus noise: 1 / ratio is near 57, but wz does not follow."""
    rng = np.random.default_rng(0)
    rows = [
        f"a,{i},0.3,0,{c},0.3,0,{0.02 * c + 0.01 * rng.standard_normal()}"
        for i, c in enumerate(rng.uniform(-0.5, 0.5, 30))
    ]
    assert read_log(write(tmp_path, rows)).steps == 30


def test_missing_file_and_bad_arrays(tmp_path):
    with pytest.raises(ValueError, match="does not exist"):
        read_log(tmp_path / "nope.csv")
    with pytest.raises(ValueError, match=r"\[B, T, 3\]"):
        write_log(tmp_path / "x.csv", np.zeros((2, 3)), np.zeros((2, 3)), 1.0)
