#!/usr/bin/env python3
"""Times Intel Embree (through the `embreex` package) on exactly the rays
lightmesh's accelerators are timed on, for a side-by-side comparison.

Usage (not part of CI):
    pip install embreex
    cargo xtask bench-rays scenes/generated/childpark.toml --dump target/rays
    python3 bench/embree_side_by_side.py target/rays

`embreex.run` casts a whole numpy batch in one call; it traces the rays on
the calling thread (one core), so compare with lightmesh at one thread too:
`RAYON_NUM_THREADS=1 cargo xtask bench-rays ...`.

Throughputs are given by wall clock and by the calling thread's CPU time
(`time.thread_time()`), which a loaded machine inflates far less; compare
the latter with bench-rays' CPU columns.
"""

import sys
import time
from pathlib import Path

import numpy as np
from embreex import rtcore_scene as rtcs
from embreex.mesh_construction import TriangleMesh


def load(dir_: Path, name: str, width: int) -> np.ndarray:
    data = np.fromfile(dir_ / name, dtype="<f4")
    return data.reshape(-1, width)


def median_times(runs: int, f) -> tuple[float, float]:
    """Medians of the wall-clock and of the thread CPU times of `runs` calls."""
    wall, cpu = [], []
    for _ in range(runs):
        t, c = time.perf_counter(), time.thread_time()
        f()
        cpu.append(time.thread_time() - c)
        wall.append(time.perf_counter() - t)
    return sorted(wall)[len(wall) // 2], sorted(cpu)[len(cpu) // 2]


def main() -> None:
    if len(sys.argv) < 2:
        sys.exit(__doc__)
    dir_ = Path(sys.argv[1])
    runs = int(sys.argv[2]) if len(sys.argv) > 2 else 3
    tris = load(dir_, "triangles.f32", 9).reshape(-1, 3, 3)
    primary = load(dir_, "primary.f32", 6)
    shadow = load(dir_, "shadow.f32", 6)

    t = time.perf_counter()
    scene = rtcs.EmbreeScene()
    TriangleMesh(scene, tris)
    # Embree builds lazily on the first query; time one tiny query with it.
    scene.run(primary[:1, :3].copy(), primary[:1, 3:].copy())
    build = time.perf_counter() - t

    po, pd = np.ascontiguousarray(primary[:, :3]), np.ascontiguousarray(primary[:, 3:])
    so, sd = np.ascontiguousarray(shadow[:, :3]), np.ascontiguousarray(shadow[:, 3:])
    # Shadow segments end at t = 1 - 1e-5, as in lightmesh.
    sdist = np.full(len(so), 1.0 - 1e-5, dtype=np.float32)

    tp_wall, tp_cpu = median_times(runs, lambda: scene.run(po, pd))
    ts_wall, ts_cpu = median_times(runs, lambda: scene.run(so, sd, dists=sdist, query="OCCLUDED"))
    print(f"embree: {len(tris)} triangles, build {build * 1e3:.1f} ms (includes one query)")
    print(
        "| accel | build (ms) | primary wall (Mrays/s) | primary CPU (Mrays/s) "
        "| shadow wall (Mrays/s) | shadow CPU (Mrays/s) |"
    )
    print("|---|---:|---:|---:|---:|---:|")
    rate = lambda n, s: f"{n / s / 1e6:.4f}"
    print(
        f"| embree (1 thread) | {build * 1e3:.1f} | {rate(len(po), tp_wall)} | {rate(len(po), tp_cpu)} "
        f"| {rate(len(so), ts_wall)} | {rate(len(so), ts_cpu)} |"
    )


if __name__ == "__main__":
    main()
