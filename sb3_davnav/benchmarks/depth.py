"""Speed of uncached depth rendering on a generated multi-room home.

Renders from the navigation graph's own nodes (where an agent stands) facing one of the
four grid headings, one image per :meth:`DepthRenderer.render` call, on one thread; also
times :meth:`DepthRenderer.render_many` in batches. Figures are medians over repeats: the
machine may be shared, so single runs are noisy.

Run it with ``sb3-davnav bench depth`` or ``python -m sb3_davnav.benchmarks.depth``.
"""

from __future__ import annotations

import time

import numpy as np

from sb3_davnav.datasets.embedded import FAMILIES
from sb3_davnav.world.depth import DepthRenderer
from sb3_davnav.world.floorplan import FloorPlan, generate_floorplan
from sb3_davnav.world.scene import build_graph

__all__ = ["main", "run"]

_MIN_ROOMS = 4  # "multi-room": a home with at least this many rooms
_BATCH = 16


def _multi_room_plan(family: str, seed: int) -> FloorPlan:
    """The first plan of ``family`` from seed ``seed`` on with at least ``_MIN_ROOMS`` rooms."""
    params = FAMILIES[family].params
    for s in range(seed, seed + 1000):
        plan = generate_floorplan(params, s)
        if len(plan.rooms) >= _MIN_ROOMS and plan.furniture:
            return plan
    raise RuntimeError(f"no {family} plan with {_MIN_ROOMS} rooms in seeds {seed}..{seed + 999}")


def run(num_renders: int = 2000, seed: int = 0, repeats: int = 5, family: str = "replica_like") -> dict:
    """Time ``repeats`` rounds of ``num_renders`` uncached renders at random nodes/headings.

    Returns a dict with ``renders_per_s`` (median over repeats, one ``render`` call per
    image), ``batched_renders_per_s`` (``render_many`` in batches of 16), ``ms_per_render``,
    every repeat's figure, and the plan's size (area m^2, rooms, walls, furniture pieces).
    """
    if num_renders < 1:
        raise ValueError(f"num_renders must be >= 1, got {num_renders}")
    if repeats < 1:
        raise ValueError(f"repeats must be >= 1, got {repeats}")
    if family not in FAMILIES:
        raise ValueError(f"family must be one of {sorted(FAMILIES)}, got {family!r}")
    plan = _multi_room_plan(family, seed)
    _, positions, _ = build_graph(plan, FAMILIES[family].grid_size)
    rng = np.random.default_rng(seed)
    nodes = rng.integers(len(positions), size=num_renders)
    xs, ys = positions[nodes, 0], positions[nodes, 1]
    headings = 90.0 * rng.integers(4, size=num_renders)

    renderer = DepthRenderer(plan)
    renderer.render(float(xs[0]), float(ys[0]), float(headings[0]))  # warm-up, not timed

    single: list[float] = []
    batched: list[float] = []
    for _ in range(repeats):
        start = time.perf_counter()
        for x, y, h in zip(xs.tolist(), ys.tolist(), headings.tolist()):
            renderer.render(x, y, h)
        single.append(num_renders / (time.perf_counter() - start))

        start = time.perf_counter()
        for i in range(0, num_renders, _BATCH):
            renderer.render_many(xs[i : i + _BATCH], ys[i : i + _BATCH], headings[i : i + _BATCH])
        batched.append(num_renders / (time.perf_counter() - start))

    rate = float(np.median(single))
    return {
        "renders_per_s": rate,
        "batched_renders_per_s": float(np.median(batched)),
        "ms_per_render": 1000.0 / rate,
        "repeats_renders_per_s": single,
        "repeats_batched_renders_per_s": batched,
        "num_renders": num_renders,
        "repeats": repeats,
        "family": family,
        "plan_seed": plan.seed,
        "plan_area_m2": plan.area,
        "plan_rooms": len(plan.rooms),
        "plan_walls": int(len(plan.walls)),
        "plan_furniture": len(plan.furniture),
        "graph_nodes": int(len(positions)),
    }


def main(quick: bool = False) -> dict:
    """Print the depth rendering figures for both scene families; ``quick`` for a smoke run."""
    num_renders, repeats = (200, 2) if quick else (2000, 5)
    results = {}
    for family in FAMILIES:
        r = run(num_renders=num_renders, repeats=repeats, family=family)
        results[family] = r
        print(
            f"depth [{family}: {r['plan_area_m2']:.0f} m^2, {r['plan_rooms']} rooms, "
            f"{r['plan_walls']} walls, {r['plan_furniture']} furniture]: "
            f"{r['renders_per_s']:.0f} renders/s ({r['ms_per_render']:.2f} ms each, one core, "
            f"median of {repeats} x {num_renders}); batched x{_BATCH}: "
            f"{r['batched_renders_per_s']:.0f} renders/s"
        )
    return results


if __name__ == "__main__":
    main()
