"""Figures of the paper drawn from our own data (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt
import numpy as np

from geomagnav.atomic import write_atomic
from geomagnav.envs.tasks import places
from geomagnav.field import FieldGrid
from geomagnav.field.models import FIELD_LABELS, crust_ned
from geomagnav.field.wmmhr import WMMHR_CORE_DEGREE, WMMHR_DEGREE

if TYPE_CHECKING:
    from geomagnav.experiments.evaluate import Run
    from geomagnav.experiments.metrics import Episode

PAPER_CITIES = ("Boma", "N'dalatando", "Luanda", "Lobito", "Huambo", "Menongue")


def save_figure(fig: plt.Figure, path: str | Path) -> Path:
    """Save a figure atomically as PNG and close it."""
    path = Path(path)
    write_atomic(path, lambda fh: fig.savefig(fh, format="png", dpi=130, bbox_inches="tight"))
    plt.close(fig)
    return path


def _map_step(grid: FieldGrid) -> int:
    return max(1, round(10.0 / grid.h))  # ~10 km resolution is plenty for a map


def field_background(ax: plt.Axes, grid: FieldGrid, channel: int = -1, cmap: str = "viridis",
                     alpha: float = 1.0) -> matplotlib.cm.ScalarMappable:
    """Draw one field quantity over the region's plane (e east km on x, n north km on y).

    ``channel`` 0, 1, 2 is X, Y, Z; -1 is the total intensity F. Returns the mappable for a colorbar.
    """
    nodes = grid.nodes[::_map_step(grid), ::_map_step(grid)]
    values = np.linalg.norm(nodes[..., :3], axis=-1) if channel < 0 else nodes[..., channel]
    return map_background(ax, grid, values, cmap=cmap, alpha=alpha)


def map_background(ax: plt.Axes, grid: FieldGrid, values: np.ndarray, cmap: str = "viridis", alpha: float = 1.0,
                   symmetric: bool = False) -> matplotlib.cm.ScalarMappable:
    """Draw ``values`` given at every ~10 km node of the grid (``grid.nodes[::step, ::step]``, step
    from :func:`_map_step`) over the region's plane, contoured; ``symmetric``: colour limits ±max|v|."""
    step = _map_step(grid)
    n = grid.n0 + np.arange(grid.shape[0])[::step] * grid.h
    e = grid.e0 + np.arange(grid.shape[1])[::step] * grid.h
    limit = float(np.max(np.abs(values))) if symmetric else None
    mesh = ax.pcolormesh(e, n, values, cmap=cmap, shading="auto", alpha=alpha, rasterized=True,
                         vmin=-limit if limit else None, vmax=limit)
    ax.contour(e, n, values, levels=12, colors="white", linewidths=0.4, alpha=0.6, linestyles="solid")
    draw_region_outline(ax, grid)
    ax.set_xlabel(f"easting (km, {grid.region.crs})")
    ax.set_ylabel("northing (km)")
    ax.set_aspect("equal")
    return mesh


def draw_region_outline(ax: plt.Axes, grid: FieldGrid) -> None:
    r = grid.region
    t = np.linspace(0, 1, 100)
    lats = np.concatenate([np.full_like(t, r.lat_min), r.lat_min + t * (r.lat_max - r.lat_min),
                           np.full_like(t, r.lat_max), r.lat_max - t * (r.lat_max - r.lat_min)])
    lons = np.concatenate([r.lon_min + t * (r.lon_max - r.lon_min), np.full_like(t, r.lon_max),
                           r.lon_max - t * (r.lon_max - r.lon_min), np.full_like(t, r.lon_min)])
    n, e = r.to_plane(lats, lons)
    ax.plot(e, n, color="black", linewidth=1.0, label="navigable area")


def draw_cities(ax: plt.Axes, grid: FieldGrid, names: tuple[str, ...] = PAPER_CITIES) -> None:
    """Mark the named places that lie in the region (none, for a region away from the paper's)."""
    for name in names:
        lat, lon = places()[name]
        if not grid.region.contains(lat, lon):
            continue
        n, e = grid.region.to_plane(lat, lon)
        ax.plot(e, n, marker="o", color="red", markeredgecolor="white", markersize=5)
        ax.annotate(name, (e, n), xytext=(4, 4), textcoords="offset points", fontsize=8, color="black",
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.7, "lw": 0})


def plot_field_maps(grid: FieldGrid, path: str | Path) -> Path:
    """Paper Figure 5: F, X, Y, Z of the grid's field model over the region, the paper's six cities
    marked if in it."""
    fig, axes = plt.subplots(2, 2, figsize=(11, 10), constrained_layout=True)
    for ax, (channel, title) in zip(axes.flat, [(-1, "F (total intensity)"), (0, "X (north)"),
                                                (1, "Y (east)"), (2, "Z (down)")], strict=True):
        mesh = field_background(ax, grid, channel)
        draw_cities(ax, grid)
        ax.set_title(f"{title}, nT")
        fig.colorbar(mesh, ax=ax, label="nT", shrink=0.85)
    fig.suptitle(f"{FIELD_LABELS[grid.spec.field]} at {grid.spec.when.isoformat()}, {grid.spec.height_km:g} km: "
                 f"{grid.region.label()}")
    return save_figure(fig, path)


def crust_map_path(path: str | Path) -> Path:
    """Where ``geomagnav field --field wmmhr --plot PATH`` writes the crust's maps: PATH's name with
    ``-crust`` before its suffix, in the same folder (``maps.png`` -> ``maps-crust.png``)."""
    path = Path(path)
    return path.with_name(f"{path.stem}-crust{path.suffix}")


def plot_crust_maps(grid: FieldGrid, path: str | Path) -> Path | None:
    """The crustal part of the grid's model over the region (WMMHR2025: the model minus its own
    degree-15 core, degrees 16 to 133), synthesised directly at the map's ~10 km nodes: the total-field
    anomaly ΔF = |core + crust| − |core| and the crust's X, Y, Z, in nT. Written to
    :func:`crust_map_path` of ``path``; None (nothing written) for a model without a crust (IGRF-14)."""
    spec, step = grid.spec, _map_step(grid)
    nodes = grid.nodes[::step, ::step]
    crust = crust_ned(spec.field, nodes[..., 9], nodes[..., 10], spec.height_km, spec.when)
    if crust is None:
        return None
    total = nodes[..., :3]  # the grid's model, core and crust
    anomaly = np.linalg.norm(total, axis=-1) - np.linalg.norm(total - crust, axis=-1)
    fig, axes = plt.subplots(2, 2, figsize=(11, 10), constrained_layout=True)
    for ax, (values, title) in zip(axes.flat, [(anomaly, "ΔF (total-field anomaly)"), (crust[..., 0], "X (north)"),
                                                (crust[..., 1], "Y (east)"), (crust[..., 2], "Z (down)")],
                                   strict=True):
        mesh = map_background(ax, grid, values, cmap="RdBu_r", symmetric=True)
        draw_cities(ax, grid)
        ax.set_title(f"crust {title}, nT")
        fig.colorbar(mesh, ax=ax, label="nT", shrink=0.85)
    fig.suptitle(f"{FIELD_LABELS[spec.field]} crust (degrees {WMMHR_CORE_DEGREE + 1}–{WMMHR_DEGREE}) at "
                 f"{spec.when.isoformat()}, {spec.height_km:g} km: {grid.region.label()}")
    return save_figure(fig, crust_map_path(path))


NAVIGATOR_COLORS = {"ppo-lstm": "#d62728", "ppo-lstm-noisefree": "#9467bd", "ppo": "#1f77b4", "mpsc": "#2ca02c",
                    "mpsc-oracle": "#17becf", "filter-oracle": "#8c564b", "de": "#ff7f0e"}


def draw_trajectories(ax: plt.Axes, grid: FieldGrid, tracks: dict[str, list[np.ndarray]], starts: np.ndarray,
                      targets: np.ndarray, labels: list[str] | None = None, zoom: bool = True,
                      pad_km: float = 40.0) -> matplotlib.cm.ScalarMappable:
    """Trajectories (plane km) of several navigators over a grey F map; starts ▲, targets ★.

    ``tracks`` maps a navigator name to one (T+1, 2) trajectory per task; ``labels`` name the tasks
    at their starts. Returns the map's mappable for a colorbar.
    """
    mesh = field_background(ax, grid, -1, cmap="Greys", alpha=0.45)
    for name, trajs in tracks.items():
        color = NAVIGATOR_COLORS.get(name)
        for i, tr in enumerate(trajs):
            ax.plot(tr[:, 1], tr[:, 0], color=color, linewidth=1.3, alpha=0.9, label=name if i == 0 else None)
    ax.scatter(starts[:, 1], starts[:, 0], marker="^", s=60, color="black", zorder=5, label="start")
    ax.scatter(targets[:, 1], targets[:, 0], marker="*", s=140, color="gold", edgecolor="black", zorder=5,
               label="target")
    for i, name in enumerate(labels or []):
        ax.annotate(name, (starts[i, 1], starts[i, 0]), xytext=(5, -10), textcoords="offset points", fontsize=8,
                    bbox={"boxstyle": "round,pad=0.15", "fc": "white", "alpha": 0.7, "lw": 0})
    if zoom:
        pts = np.vstack([starts, targets, *[t for trajs in tracks.values() for t in trajs]])
        span = max(np.ptp(pts[:, 0]), np.ptp(pts[:, 1])) / 2 + pad_km  # square view: equal aspect
        centre_n, centre_e = (pts[:, 0].max() + pts[:, 0].min()) / 2, (pts[:, 1].max() + pts[:, 1].min()) / 2
        ax.set_xlim(max(centre_e - span, grid.e0), min(centre_e + span, grid.e1))
        ax.set_ylim(max(centre_n - span, grid.n0), min(centre_n + span, grid.n1))
    return mesh


def plot_trajectories(grid: FieldGrid, tracks: dict[str, list[np.ndarray]], starts: np.ndarray,
                      targets: np.ndarray, path: str | Path, title: str = "", labels: list[str] | None = None,
                      zoom: bool = True, signature: np.ndarray | None = None) -> Path:
    """One map of several navigators' trajectories on several tasks (see :func:`draw_trajectories`);
    ``signature`` (M, 2) plane km: the nodes where H and Z match the target's, drawn as dots
    (:mod:`geomagnav.envs.identifiability`)."""
    fig, ax = plt.subplots(figsize=(8.5, 8), constrained_layout=True)
    mesh = draw_trajectories(ax, grid, tracks, starts, targets, labels, zoom)
    if signature is not None and len(signature):
        ax.scatter(signature[:, 1], signature[:, 0], s=2, color="tab:purple", alpha=0.5, zorder=3,
                   label="H and Z as the target's")
    fig.colorbar(mesh, ax=ax, label="F, total intensity (nT)", shrink=0.7)
    ax.legend(loc="best", fontsize=8, framealpha=0.85)
    ax.set_title(title)
    return save_figure(fig, path)


@dataclass
class Panel:
    """One task of a multi-panel trajectory figure: every navigator's trajectory on it."""

    title: str
    tracks: dict[str, np.ndarray]  # navigator -> (T+1, 2) plane km
    start: np.ndarray  # (2,) plane km
    target: np.ndarray  # (2,)
    note: str = ""  # drawn in a box in the panel's upper left corner (e.g. each navigator's outcome)


def _emptiest_corner(ax: plt.Axes, x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """The axes-fraction anchor of the corner quadrant holding the fewest of the points (x, y)."""
    (x0, x1), (y0, y1) = ax.get_xlim(), ax.get_ylim()
    fx, fy = (x - x0) / (x1 - x0), (y - y0) / (y1 - y0)
    corners = [(0.015, 0.985), (0.985, 0.985), (0.015, 0.015), (0.985, 0.015)]
    counts = [np.sum(((fx < 0.5) == (cx < 0.5)) & ((fy > 0.5) == (cy > 0.5))) for cx, cy in corners]
    return corners[int(np.argmin(counts))]


def plot_trajectory_panels(grid: FieldGrid, panels: list[Panel], path: str | Path, ncols: int = 3,
                           title: str = "") -> Path:
    """Paper Figures 7 and 10: one zoomed map per task, every navigator on it, one shared legend."""
    nrows = -(-len(panels) // ncols)
    fig, axes = plt.subplots(nrows, ncols, figsize=(5.2 * ncols, 5.0 * nrows + 0.6), constrained_layout=True,
                             squeeze=False)
    mesh = None
    for ax, panel in zip(axes.flat, panels, strict=False):
        mesh = draw_trajectories(ax, grid, {k: [v] for k, v in panel.tracks.items()}, panel.start[None],
                                 panel.target[None])
        ax.set_title(panel.title, fontsize=10)
        if panel.note:
            points = np.vstack([panel.start[None], panel.target[None], *panel.tracks.values()])
            x, y = _emptiest_corner(ax, points[:, 1], points[:, 0])
            ax.text(x, y, panel.note, transform=ax.transAxes, va="top" if y > 0.5 else "bottom",
                    ha="left" if x < 0.5 else "right", fontsize=7.5, zorder=6,
                    bbox={"boxstyle": "round,pad=0.3", "fc": "white", "alpha": 0.8, "lw": 0})
    for ax in axes.flat[len(panels):]:
        ax.axis("off")
    handles, names = axes.flat[0].get_legend_handles_labels()
    fig.legend(handles, names, loc="outside lower center", ncol=len(names), fontsize=9, framealpha=0.9)
    if mesh is not None:
        fig.colorbar(mesh, ax=axes, label="F, total intensity (nT)", shrink=0.6)
    if title:
        fig.suptitle(title)
    return save_figure(fig, path)


def _outcome(ep: Episode) -> str:
    return f"reached, path {ep.path_km:.0f} km" if ep.success else f"failed, ended {ep.final_error_km:.0f} km away"


def trajectory_panels(runs: dict[str, Run], grid: FieldGrid, names: list[str]) -> list[Panel]:
    """One panel per task of the runs (all on the same tasks), every navigator's trajectory on it."""
    region = grid.region
    first = next(iter(runs.values()))
    panels = []
    for i, task in enumerate(first.tasks):
        ep0 = first.episodes[i]
        note = "\n".join(f"{label}: {_outcome(run.episodes[i])}" for label, run in runs.items())
        target = np.array(region.to_plane(*task.target))
        panels.append(Panel(f"{names[i]}, {ep0.straight_km:.0f} km",
                            {label: run.episodes[i].trajectory for label, run in runs.items()},
                            ep0.trajectory[0], target, note))
    return panels
