"""MPSC and DE on the real IGRF-14 grid."""

from __future__ import annotations

import numpy as np
import pytest

from geomagnav.agents.classical.de import DE
from geomagnav.agents.classical.filter_oracle import FilterOracle, FilterState, weave_offset
from geomagnav.agents.classical.mpsc import MPSC, MPSCOracle
from geomagnav.envs import NavConfig, NavCore
from geomagnav.envs.noise import parse_noise
from geomagnav.envs.tasks import place_task, random_tasks
from geomagnav.experiments.evaluate import run_tasks
from geomagnav.field import FieldGrid


@pytest.mark.parametrize("navigator", [MPSC(), MPSCOracle(), FilterOracle()],
                         ids=["mpsc", "mpsc-oracle", "filter-oracle"])
def test_mpsc_reaches_lobito_from_luanda_without_noise(grid: FieldGrid, navigator) -> None:
    task = place_task(grid.region, "Luanda", "Lobito")
    ep = run_tasks(navigator, [task], NavConfig(), grid, seed=0, progress=False).episodes[0]
    assert ep.success
    assert ep.final_error_km < 10.0
    assert ep.path_km < 1.3 * ep.straight_km  # a near-direct route, not a search


def test_mpsc_gradient_estimate_matches_the_true_gradient(grid: FieldGrid) -> None:
    """After its probe the map-free fit recovers G in its own frame (rotated by the unknown heading)."""
    task = place_task(grid.region, "Luanda", "Lobito")
    core = NavCore(1, NavConfig(), grid, autoreset=False)
    region = grid.region
    core.reset(seed=2, starts=np.array([region.to_plane(*task.start)]),
               targets=np.array([region.to_plane(*task.target)]))
    phi0 = float(core.heading[0])
    nav, state, obs = MPSC(), None, core.obs.astype(np.float32)
    for t in range(12):
        actions, state = nav.predict(obs, state, np.array([t == 0]))
        obs, *_ = core.step(actions)
    nav._record(state, obs.astype(np.float64))
    g_own, _, ok, _ = nav._fit(state, np.array([0]), nav.forgetting, nav.short_window)
    rot = np.array([[np.cos(phi0), -np.sin(phi0)], [np.sin(phi0), np.cos(phi0)]])  # own frame -> plane
    g_true = grid.gradient(*core.pos[0])
    assert ok[0]
    np.testing.assert_allclose(g_own[0] @ rot.T, g_true, atol=0.3)  # nT/km, against |G| up to ~8


@pytest.mark.parametrize("oracle", [MPSCOracle, FilterOracle])
def test_oracles_refuse_to_run_unbound(oracle) -> None:
    with pytest.raises(RuntimeError, match="bound"):
        oracle().predict(np.zeros((1, 6)))


def test_filter_oracle_heads_for_the_target_of_a_linear_field(grid: FieldGrid) -> None:
    """On a linear field one noise-free constraint G T = G p + B_t − B pins T: the first turn
    points the vehicle straight at the target (hand-computed bearing)."""
    core = NavCore(1, NavConfig(), grid, autoreset=False)
    start = np.array([grid.region.to_plane(*place_task(grid.region, "Huambo", "Luanda").start)])
    target = start + np.array([[100.0, 80.0]])
    core.reset(seed=0, starts=start, targets=target)
    g = np.array([[7.6, 0.4], [0.1, 0.5], [4.3, -0.2]])  # nT/km
    core.true_gradients = lambda: np.repeat(g[None], core.num_envs, 0)  # a linear field
    obs = np.concatenate([np.zeros(3), g @ (target[0] - start[0])])[None]  # B_t − B = G (T − p)
    nav = FilterOracle(margin=0.0)  # no pull-back along the (here 1 nT-wide) uncertainty axis
    nav.bind(core)
    action, _ = nav.predict(obs, None, np.array([True]))
    bearing = np.arctan2(80.0, 100.0)
    turn = float(action[0, 0]) * np.pi
    # the turn passes through a float32 action: ~3e-7 rad a float32 unit of it
    assert np.angle(np.exp(1j * (core.heading[0] + turn - bearing))) == pytest.approx(0.0, abs=1e-5)
    assert float(action[0, 1]) == pytest.approx(-1.0)  # 3 km, the shortest step (clipped to −1)


def test_filter_state_rebuilds_the_trapezoid_least_squares_at_the_current_gradient() -> None:
    """The forgotten sums give the same Λ, η as the weighted least squares written out over the stored
    constraints with Ḡ_j = ½(G_j + G_now), and the plain sums of G_j for the tangent rule."""
    rng = np.random.default_rng(3)
    n, steps, lam = 4, 7, np.array([0.9, 0.95, 0.0, 0.5])
    s = FilterState.empty(n)
    gs = rng.normal(size=(steps, n, 3, 2))  # nT/km
    ps, dbs = rng.normal(size=(steps, n, 2)) * 50, rng.normal(size=(steps, n, 3)) * 90  # km, nT
    r_inv = rng.uniform(0.5, 2.0, size=(n, 3))
    for j in range(steps):
        s.add(gs[j], r_inv, lam, ps[j], dbs[j])
    g_now = gs[-1]
    for v in range(n):
        info, vec = np.zeros((2, 2)), np.zeros(2)
        info_t, vec_t = np.zeros((2, 2)), np.zeros(2)
        for j in range(steps):
            w = lam[v] ** (steps - 1 - j)
            gbar = 0.5 * (gs[j, v] + g_now[v])
            r = np.diag(r_inv[v])
            info += w * gbar.T @ r @ gbar
            vec += w * gbar.T @ r @ (gbar @ ps[j, v] + dbs[j, v])
            info_t += w * gs[j, v].T @ r @ gs[j, v]
            vec_t += w * gs[j, v].T @ r @ (gs[j, v] @ ps[j, v] + dbs[j, v])
        # the recursively forgotten sums against these written-out ones: float64 rounding, relative 1e-10
        # of entries up to ~10 (Λ) and ~1e3 (η); atol for the entries that cancel to near 0
        got_info, got_vec = s.information(g_now, r_inv, "trapezoid")
        np.testing.assert_allclose(got_info[v], info, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(got_vec[v], vec, rtol=1e-10, atol=1e-7)
        got_info, got_vec = s.information(g_now, r_inv, "tangent")
        np.testing.assert_allclose(got_info[v], info_t, rtol=1e-10, atol=1e-9)
        np.testing.assert_allclose(got_vec[v], vec_t, rtol=1e-10, atol=1e-7)


def test_weave_offset_switches_sides_near_the_target_line_only() -> None:
    """Covariance with σ 2 km across the line (n) and 50 km along it (e): within 3σ = 6 km of the line the
    heading offset is ±20°, switching every 4 steps; farther it is 0."""
    cov = np.repeat(np.diag([4.0, 2500.0])[None], 4, axis=0)
    d = np.array([[5.0, 80.0], [5.0, 80.0], [-5.9, -30.0], [7.0, 10.0]])  # km: across 5, 5, 5.9, 7
    steps = np.array([1, 4, 9, 1])
    offset = weave_offset(d, cov, steps, np.radians(20.0), 4, 3.0)
    np.testing.assert_allclose(np.degrees(offset), [20.0, -20.0, 20.0, 0.0])  # ±20° through radians and back


def test_filter_oracle_averages_noise_that_misleads_mpsc_oracle(grid: FieldGrid) -> None:
    """At 100 nT both know the true gradient; only the filter averages the measurements
    (measured on these 40 tasks: SR 95.0 % / SPL 77.0 % against 85.0 % / 33.5 %)."""
    tasks = random_tasks(grid, 40, seed=5)
    config = NavConfig(noise=parse_noise("100"))
    filt = run_tasks(FilterOracle(), tasks, config, grid, seed=5, progress=False).metrics()
    mpsc = run_tasks(MPSCOracle(), tasks, config, grid, seed=5, progress=False).metrics()
    assert filt["sr"] >= 0.85
    assert filt["spl"] > mpsc["spl"] + 0.2


def test_de_path_includes_every_probe_move(grid: FieldGrid) -> None:
    """A tiny task: the recorded path is the sum of every commanded step, probes included."""
    core = NavCore(1, NavConfig(max_steps=30), grid, autoreset=False)
    start = np.array(grid.region.to_plane(-10.0, 15.0))
    core.reset(seed=0, starts=start[None], targets=(start + np.array([0.0, 120.0]))[None])
    nav, state, obs, commanded = DE(seed=1), None, core.obs.astype(np.float32), 0.0
    for t in range(30):
        actions, state = nav.predict(obs, state, np.array([t == 0]))
        commanded += 4.0 + float(np.clip(actions[0, 1], -1, 1))
        obs, _, terminated, truncated, _ = core.step(actions)
        if terminated[0] or truncated[0]:
            break
    assert state.evaluations[0] == t + 1  # one fitness evaluation per move
    assert core.path[0] == pytest.approx(commanded)  # approx's default 1e-6: the same steps summed twice
    ep = run_tasks(DE(seed=1), [place_task(grid.region, "-10,15", "-10,16.1")], NavConfig(max_steps=30),
                   grid, seed=0, progress=False).episodes[0]
    assert ep.path_km == pytest.approx(ep.steps * 4.0, rel=0.26)  # every step moved 3-5 km


def test_de_uses_its_own_seed_only(grid: FieldGrid) -> None:
    task = place_task(grid.region, "Huambo", "Menongue")
    a = run_tasks(DE(seed=3), [task], NavConfig(), grid, seed=0, progress=False).episodes[0]
    b = run_tasks(DE(seed=3), [task], NavConfig(), grid, seed=0, progress=False).episodes[0]
    c = run_tasks(DE(seed=4), [task], NavConfig(), grid, seed=0, progress=False).episodes[0]
    np.testing.assert_array_equal(a.trajectory, b.trajectory)
    assert len(a.trajectory) != len(c.trajectory) or not np.array_equal(a.trajectory, c.trajectory)



def test_de_searches_a_task_the_same_alone_as_among_others(grid: FieldGrid) -> None:
    # Each vehicle's search draws from a stream keyed by DE's seed and its first reading, never by its
    # place in the batch: the last of five noisy tasks flies alone as it flew among them.
    tasks, config = random_tasks(grid, 5, seed=2), NavConfig(noise=parse_noise(100.0))
    together = run_tasks(DE(seed=3), tasks, config, grid, seed=0, progress=False).episodes[-1]
    alone = run_tasks(DE(seed=3), tasks[-1:], config, grid, seed=0, progress=False).episodes[0]
    np.testing.assert_array_equal(together.trajectory, alone.trajectory)

def test_navigators_reject_bad_observations() -> None:
    with pytest.raises(ValueError, match="shape"):
        MPSC().predict(np.zeros((2, 5)))


# ---------------------------------------------------------------------- the strapdown sensor
STRAPDOWN = NavConfig(sensor="strapdown")


def test_mpsc_reaches_menongue_from_huambo_under_the_strapdown_sensor(grid: FieldGrid) -> None:
    """Map-free on the body-frame reading: it compares H and Z with the target's (its 405 km for the
    297 km straight line, measured: the declination no longer helps across the weak direction)."""
    task = place_task(grid.region, "Huambo", "Menongue")
    ep = run_tasks(MPSC(sensor="strapdown"), [task], STRAPDOWN, grid, seed=0, progress=False).episodes[0]
    assert ep.success and ep.final_error_km < 10.0
    assert ep.path_km < 1.5 * ep.straight_km


def test_strapdown_mpsc_sees_only_what_no_rotation_changes(grid: FieldGrid) -> None:
    """Its decisions on a body-frame reading are those on any rotation of it about the vertical: it
    reads (H, Z), never the heading hidden in the horizontal components."""
    core = NavCore(8, STRAPDOWN, grid, autoreset=False)
    obs = core.reset(seed=4).astype(np.float64)
    turned = obs.copy()
    c, s = np.cos(0.7), np.sin(0.7)
    turned[:, 0], turned[:, 1] = c * obs[:, 0] + s * obs[:, 1], -s * obs[:, 0] + c * obs[:, 1]
    a, b = MPSC(sensor="strapdown"), MPSC(sensor="strapdown")
    sa = sb = None
    for t in range(10):
        act_a, sa = a.predict(obs, sa, np.full(8, t == 0))
        act_b, sb = b.predict(turned, sb, np.full(8, t == 0))
        np.testing.assert_allclose(act_a, act_b, atol=1e-6)
        obs, *_ = core.step(act_a)
        obs = obs.astype(np.float64)
        turned = obs.copy()
        turned[:, 0], turned[:, 1] = c * obs[:, 0] + s * obs[:, 1], -s * obs[:, 0] + c * obs[:, 1]


@pytest.mark.parametrize("navigator", [MPSCOracle(), FilterOracle()], ids=["mpsc-oracle", "filter-oracle"])
def test_oracles_read_the_strapdown_sensor_with_the_true_heading(grid: FieldGrid, navigator) -> None:
    task = place_task(grid.region, "Luanda", "Lobito")
    ep = run_tasks(navigator, [task], STRAPDOWN, grid, seed=0, progress=False).episodes[0]
    assert ep.success and ep.final_error_km < 10.0 and ep.path_km < 1.3 * ep.straight_km


@pytest.mark.parametrize("navigator, config", [(MPSC(), STRAPDOWN), (DE(sensor="strapdown"), NavConfig())],
                         ids=["ned-mpsc-on-strapdown", "strapdown-de-on-ned"])
def test_a_navigator_refuses_the_other_sensor(grid: FieldGrid, navigator, config: NavConfig) -> None:
    task = place_task(grid.region, "Luanda", "Lobito")
    with pytest.raises(ValueError, match="sensor") as err:
        run_tasks(navigator, [task], config, grid, seed=0, progress=False)
    assert "\n" not in str(err.value)


def test_magnetic_filter_oracle_sees_only_h_and_z() -> None:
    """∇H = (X ∇X + Y ∇Y) / H, the Y row empty, ∇Z as it is; readings become (H, 0, Z) (hand-computed)."""
    from geomagnav.agents.classical.filter_oracle import MagneticFilterOracle

    class Core:
        def true_field(self) -> np.ndarray:
            return np.array([[3000.0, 4000.0, -20000.0]])  # H = 5000 nT

        def true_gradients(self) -> np.ndarray:
            return np.array([[[1.0, 2.0], [0.5, -1.0], [4.0, 0.0]]])

    g = MagneticFilterOracle().gradient(Core())  # type: ignore[arg-type]
    np.testing.assert_allclose(g[0], [[(3000 * 1 + 4000 * 0.5) / 5000, (3000 * 2 - 4000 * 1) / 5000], [0, 0], [4, 0]])


def test_magnetic_filter_oracle_reaches_its_target_under_strapdown() -> None:
    """On a training region (25°N–35°N, 5°E–15°E, of geomagnav.field.world), noise-free."""
    from geomagnav.agents.registry import make_navigator
    from geomagnav.field import GridSpec, Region

    grid = FieldGrid.load(GridSpec(region=Region(29.0, 31.0, 9.0, 11.0)))
    tasks = random_tasks(grid, 4, seed=2, min_km=40, max_km=120)
    run = run_tasks(make_navigator("magnetic-filter-oracle"), tasks, NavConfig(grid=grid.spec, sensor="strapdown"),
                    grid, seed=2, progress=False)
    assert run.metrics()["sr"] == 1.0
