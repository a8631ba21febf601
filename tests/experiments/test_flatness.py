"""The rounding-flatness penalty of DAgger's fit: the inputs' rounding scale, the penalty on a hand-computed map,
and a run that records and applies it."""

from __future__ import annotations

import dataclasses
import json
from pathlib import Path

import numpy as np
import pytest
import torch

from geomagnav.agents.ppo_lstm.agent import PPOLSTMAgent
from geomagnav.agents.sb3_ppo import SB3PPOPolicy
from geomagnav.envs import NavConfig
from geomagnav.envs.noise import parse_noise
from geomagnav.experiments.flatness import (
    STEP,
    masked_mean_square,
    penalty,
    penalty_along,
    rounding_scale,
    rounding_twin,
)
from geomagnav.experiments.imitate import ImitationConfig, collect, imitate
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


def test_the_penalty_along_the_rounding_of_a_linear_map_is_the_map_of_each_steps_move() -> None:
    a = torch.tensor([[0.5, -2.0, 0.0], [1.5, 0.25, 3.0]])
    x = torch.randn(5, 3, 3, generator=torch.Generator().manual_seed(1))
    moves = torch.zeros(5, 3, 3)
    moves[1, 0] = torch.tensor([1e-3, 0.0, -2e-3])
    mask = torch.ones(5, 3)
    mask[4, 0] = 0.0
    got = penalty_along(lambda v: v @ a.T, x, moves, mask)
    expected = float((a @ moves[1, 0]).square().sum()) / 14  # one moved step among 14 unmasked
    assert float(got) == pytest.approx(expected, rel=1e-3)  # float32 differences at STEP × the move


def test_a_tail_counts_only_the_largest_changes_of_the_real_steps() -> None:
    """Ten real steps with squared changes 1..10 and one padded step of 100: a tail of 0.3 counts 8, 9 and 10
    (the real steps' 70th percentile is 7.3) over all ten real steps; the padding never counts."""
    change = torch.zeros(11, 1, 2)
    change[:, 0, 0] = torch.sqrt(torch.tensor([*range(1, 11), 100.0]))
    mask = torch.ones(11, 1)
    mask[10] = 0.0
    assert float(masked_mean_square(change, mask)) == pytest.approx(5.5, rel=1e-6)
    assert float(masked_mean_square(change, mask, tail=0.3)) == pytest.approx(27 / 10, rel=1e-6)
    change.requires_grad_(True)
    masked_mean_square(change, mask, tail=0.3).backward()
    assert change.grad is not None
    assert torch.count_nonzero(change.grad[:, 0, 0]) == 3  # the steps under the cut take no gradient


@pytest.mark.parametrize("tail", [0.0, -0.5, 1.5])
def test_a_tail_that_is_not_a_share_of_the_steps_is_refused(tail: float) -> None:
    with pytest.raises(ValueError, match=r"flatness_tail must be a share of the steps in \(0, 1\]"):
        ImitationConfig(flatness=1.0, flatness_tail=tail)


def test_a_rounding_twin_moves_each_reading_by_a_float32_unit_with_the_signs_of_its_seed() -> None:
    obs = np.full((4, 6), 30_000.0)
    first, again = rounding_twin(3)(obs), rounding_twin(3)(obs)
    np.testing.assert_array_equal(first, again)
    np.testing.assert_allclose(np.abs(first - obs), 30_000.0 * 1e-7, rtol=1e-6)  # ±0.003 nT each
    assert len(np.unique(np.sign(first - obs))) == 2


def test_a_round_along_the_rounding_records_each_inputs_move() -> None:
    nav = NavConfig(noise=parse_noise("100"), sensor="strapdown")
    icfg = dataclasses.replace(SMALL, teacher="kalman", flatness=1e7, flatness_along="rounding")
    flown = collect(nav, "strapdown-kalman", icfg, seed=1, student=None)
    plain = collect(nav, "strapdown-kalman", dataclasses.replace(icfg, flatness=0.0), seed=1, student=None)
    assert plain.moves is None and flown.moves is not None and flown.moves.shape == flown.inputs.shape
    np.testing.assert_array_equal(flown.inputs, plain.inputs)  # the twin does not touch the flight
    spread = flown.inputs.std(axis=(0, 1))
    moved = np.abs(flown.moves) > 0
    assert moved.mean() > 0.1  # most steps move some input
    assert np.all(np.percentile(np.abs(flown.moves), 90, axis=(0, 1)) <= 1e-2 * spread + 1e-6)


def test_a_run_along_the_rounding_records_it_and_resumes_to_the_same_student(tmp_path: Path) -> None:
    nav = NavConfig(noise=parse_noise("100"), sensor="strapdown")
    icfg = dataclasses.replace(SMALL, teacher="kalman", flatness=1e7, flatness_along="rounding")
    steps = 2 * SMALL.num_envs * SMALL.steps

    def run(out: Path, timesteps: int, resume: bool = False) -> Path:
        recipe = Recipe(algorithm="ppo-lstm", timesteps=timesteps, seed=0, nav=nav, inputs="strapdown-kalman",
                        imitation=icfg)
        return imitate(out, recipe, resume)

    whole = run(tmp_path / "whole", steps)
    run(tmp_path / "part", steps // 2)
    resumed = run(tmp_path / "part", steps, resume=True)
    a, b = (PPOLSTMAgent.load(c.with_suffix(".safetensors")).policy.state_dict() for c in (whole, resumed))
    assert all(torch.equal(a[k], b[k]) for k in a)  # the twin's draws come again from the round's seed
    card = json.loads(whole.read_text())
    assert card["recipe"]["imitation"]["flatness_along"] == "rounding"
    assert "--flatness 1e+07 --flatness-along rounding" in card["trained"]["command"]
    assert Recipe.from_card(card).imitation == icfg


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
    assert "--flatness-tail" not in card["trained"]["command"]  # the default, every step, is not spelled out
    assert Recipe.from_card(card).imitation.flatness == 1e7
    tail = dataclasses.replace(Recipe.from_card(card), imitation=dataclasses.replace(icfg, flatness_tail=0.3))
    assert "--flatness 1e+07 --flatness-tail 0.3" in tail.command() and Recipe.from_card(tail.to_card()) == tail
    plain, flat = (SB3PPOPolicy.load(cards[w].with_suffix(".safetensors")).policy.state_dict() for w in (0.0, 1e7))
    assert any(not torch.equal(plain[k], flat[k]) for k in plain)  # the same draws, another fit


def test_a_penalty_along_something_else_is_refused() -> None:
    with pytest.raises(ValueError, match="flatness_along must be one of scale, rounding"):
        ImitationConfig(flatness=1.0, flatness_along="gradient")


@pytest.mark.parametrize("weight", [-1.0, float("nan"), float("inf")])
def test_a_weight_that_is_not_a_finite_non_negative_number_is_refused(weight: float) -> None:
    with pytest.raises(ValueError, match="flatness must be a finite weight >= 0"):
        ImitationConfig(flatness=weight)
