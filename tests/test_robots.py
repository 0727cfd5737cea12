"""Robot registry: Table 1 values, errors for unknown robots and missing tables."""

import pytest

from legnav_jax import robots


def test_registry_holds_the_robots():
    assert robots.names() == ("a1", "aliengo", "locobot", "spot")


@pytest.mark.parametrize(
    "name, radius, steps, v, w, leg",
    [  # Rethinking Sim2Real appendix, Table 1.
        ("a1", 0.24, 326, 0.23, 0.14, 0.2),
        ("aliengo", 0.32, 268, 0.28, 0.17, 0.25),
        ("spot", 0.425, 150, 0.50, 0.3, 0.44),
    ],
)
def test_table_1(name, radius, steps, v, w, leg):
    r = robots.load(name)
    assert (r.nav.success_radius, r.nav.max_steps) == (radius, steps)
    assert r.velocity_limits == (v, v, w)
    assert r.nav.leg_length == leg
    hash(r)  # usable as a static jit argument


def test_unknown_robot_lists_known_ones():
    with pytest.raises(ValueError, match="known robots: a1, aliengo, locobot, spot"):
        robots.load("go1")


def test_missing_section():
    with pytest.raises(ValueError, match=r"no \[nope\] table"):
        robots.load_section("spot", "nope")


def test_locobot_is_a_differential_drive():
    r = robots.load("locobot")
    assert r.velocity_limits == (0.7, 0.0, 3.14)  # the Kobuki base's limits, no sideways
    assert robots.load("a1").nav.max_lateral_velocity is None  # Table 1 robots: vy = vx


def test_only_legged_robots_offer_a_walking_policy():
    assert robots.names_with("locomotion") == ("a1", "aliengo", "spot")
    assert "locobot" in robots.names() and robots.names_with("nav") == robots.names()
    from legnav_jax import rma

    with pytest.raises(SystemExit):  # argparse: invalid choice 'locobot'
        rma.main(["train", "--robot", "locobot"])
