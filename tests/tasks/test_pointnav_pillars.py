"""PointNav builds its MJX backend with pillar slots only when its scenes hold cylinders,
and a backend without them refuses a scene that has one."""

from __future__ import annotations

import jax.numpy as jnp
import numpy as np
import pytest

from legnav_jax.envs import mjx_robot
from legnav_jax.robot_model import PILLAR_SLOTS
from legnav_jax.scenes.types import PAD_BOX, cylinder
from legnav_jax.tasks import pointnav


@pytest.mark.parametrize(("scenes", "slots"), [("", 0), ("families:pillars", PILLAR_SLOTS)])
def test_pillar_slots_follow_the_scenes(scenes, slots):
    config = pointnav.PointNavConfig(
        robot="a1", sim="dynamic", split="val", scenes=scenes, num_scenes=1
    )
    env, params = pointnav.make_env(config)
    assert pointnav.has_cylinders(params.scenes) == bool(slots)
    assert env.backend.config.pillar_slots == slots
    assert len(env.backend.robot.pillar_ids) == slots


def test_a_model_without_pillar_slots_refuses_a_cylinder():
    rows = jnp.asarray(np.stack([cylinder(2.0, 2.0, 0.3), PAD_BOX]))
    with pytest.raises(ValueError, match="no pillar slots"):
        mjx_robot.check_boxes(rows, pillar_slots=0)
    mjx_robot.check_boxes(rows, pillar_slots=2)
    mjx_robot.check_boxes(rows[:, :4], pillar_slots=0)  # boxes only: fine
