"""The rounding-flatness penalty of DAgger's fit: the inputs' rounding scale, the penalty on a hand-computed map,
and a run that records and applies it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import pytest
import torch

from geomagnav.agents.sb3_ppo import SB3PPOPolicy
from geomagnav.envs import NavConfig
from geomagnav.envs.noise import parse_noise
from geomagnav.experiments.flatness import STEP, penalty, rounding_scale
from geomagnav.experiments.imitate import ImitationConfig, imitate
from geomagnav.experiments.recipe import Recipe
from geomagnav.inputs.kinds import input_kind

SMALL = ImitationConfig(num_envs=16, steps=60, epochs_first=3, epochs=2, batch_episodes=8)


def test_a_float32_unit_moves_a_far_estimates_ellipse_more_than_the_reading_itself() -> None:
    """strapdown-world: its input 0 is the forward reading (tens of µT: a relative 1e-7 is a few thousandths of
    an nT), input 32 the short fit's log(1 + σ_major), which a target estimate hundreds of km off moves by a
    relative ~2e-3 (docs/reproducibility.md)."""
    scale = rounding_scale(input_kind("strapdown-world", "strapdown"), "strapdown")
    assert scale.shape == (45,)
    assert 5e-4 < scale[0] < 1e-2
    assert scale[32] > 1e-4 and scale[32] > 1e2 * 1e-7  # far above the rounding of a number of order 1


def test_the_penalty_of_a_linear_map_is_its_columns_scaled_by_the_rounding_scale() -> None:
    """mean(x) = A x: the finite difference is exact, and with the scale on one input alone each step's squared
    change is ‖A[:, i]‖² s_i² whatever the sign drawn."""
    a = torch.tensor([[0.5, -2.0, 0.0], [1.5, 0.25, 3.0]])
    x = torch.randn(7, 4, 3, generator=torch.Generator().manual_seed(1))
    scale = torch.tensor([0.0, 3e-3, 0.0])
    mask = torch.ones(7, 4)
    mask[5:, 2] = 0.0  # a shorter episode's padding counts nothing
    got = penalty(lambda v: v @ a.T, x, mask, scale, torch.Generator().manual_seed(0))
    expected = float((a[:, 1] ** 2).sum()) * 3e-3 ** 2
    assert float(got) == pytest.approx(expected, rel=1e-4)  # float32 differences at STEP × the scale
    assert STEP * 3e-3 < 1.0  # the difference stays where a network is nearly linear


def test_a_run_with_the_penalty_records_it_and_fits_another_student(tmp_path: Path) -> None:
    nav = NavConfig(noise=parse_noise("100"), sensor="strapdown")
    cards = {}
    for weight in (0.0, 1e7):
        icfg = dataclasses.replace(SMALL, teacher="magnetic-filter-oracle", flatness=weight)
        recipe = Recipe(algorithm="ppo", timesteps=2 * SMALL.num_envs * SMALL.steps, seed=0, nav=nav,
                        inputs="strapdown-world", imitation=icfg)
        cards[weight] = imitate(tmp_path / str(weight), recipe)
    card = json.loads(cards[1e7].read_text())
    assert card["recipe"]["imitation"]["flatness"] == 1e7 and "--flatness 1e+07" in card["trained"]["command"]
    assert Recipe.from_card(card).imitation.flatness == 1e7
    plain, flat = (SB3PPOPolicy.load(cards[w].with_suffix(".safetensors")).policy.state_dict() for w in (0.0, 1e7))
    assert any(not torch.equal(plain[k], flat[k]) for k in plain)  # the same draws, another fit


@pytest.mark.parametrize("weight", [-1.0, float("nan"), float("inf")])
def test_a_weight_that_is_not_a_finite_non_negative_number_is_refused(weight: float) -> None:
    with pytest.raises(ValueError, match="flatness must be a finite weight >= 0"):
        ImitationConfig(flatness=weight)
