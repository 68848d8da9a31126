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


def median_time(runs: int, f) -> float:
    times = []
    for _ in range(runs):
        t = time.perf_counter()
        f()
        times.append(time.perf_counter() - t)
    return sorted(times)[len(times) // 2]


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

    tp = median_time(runs, lambda: scene.run(po, pd))
    ts = median_time(runs, lambda: scene.run(so, sd, dists=sdist, query="OCCLUDED"))
    print(f"embree: {len(tris)} triangles, build {build * 1e3:.1f} ms (includes one query)")
    print("| accel | build (ms) | primary (Mrays/s) | shadow (Mrays/s) |")
    print("|---|---:|---:|---:|")
    print(f"| embree (1 thread) | {build * 1e3:.1f} | {len(po) / tp / 1e6:.2f} | {len(so) / ts / 1e6:.2f} |")


if __name__ == "__main__":
    main()
