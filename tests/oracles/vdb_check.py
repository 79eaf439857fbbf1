#!/usr/bin/python3
"""Oracle: the real OpenVDB library (Debian's pyopenvdb, under /usr/bin/python3) reads a VDB file
that seisocc exported and checks it against what the store holds.

Usage: vdb_check.py FILE.vdb EXPECT.json

EXPECT.json: {"grids": [{"name", "class", "half", "raw" (f32 little-endian, C order, NaN =
invalid), "lo" (index of raw's first voxel), "shape"}], "corners": [[[i, j, k], [x, y, z]], ...]}.
Checks, per grid: every voxel's value bit for bit (or its half-float value with "half"), the
active voxels exactly the valid ones, inactive voxels the background 0, the active count and
bounding box, the class; and that the transform maps each corner's index to its world
position. Prints a JSON report; exits 1 on the first failure.
"""
import json
import sys

import numpy as np
import pyopenvdb as vdb


def fail(msg):
    print(msg, file=sys.stderr)
    sys.exit(1)


def main():
    path, expect_path = sys.argv[1], sys.argv[2]
    expect = json.load(open(expect_path))
    grids = {g.name: g for g in vdb.readAll(path)[0]}
    report = {"file": path, "grids": []}
    for e in expect["grids"]:
        g = grids.get(e["name"])
        if g is None:
            fail(f"{path}: no grid {e['name']!r} (has {sorted(grids)})")
        shape = tuple(e["shape"])
        lo = tuple(e["lo"])
        want = np.fromfile(e["raw"], dtype="<f4").reshape(shape)
        valid = np.isfinite(want)
        if e.get("half"):
            want = np.where(valid, want.astype(np.float16).astype(np.float32), want)
        got = np.full(shape, np.float32(-12345.0), dtype=np.float32)
        g.copyToArray(got, ijk=lo)
        # Which voxels are active: every active value of the tree, as boxes.
        active = np.zeros(shape, dtype=bool)
        for item in g.citerOnValues():
            a = [item["min"][d] - lo[d] for d in range(3)]
            b = [item["max"][d] - lo[d] + 1 for d in range(3)]
            if min(a) < 0 or any(b[d] > shape[d] for d in range(3)):
                fail(f"{e['name']}: active value at {item['min']}..{item['max']} outside the exported box")
            active[a[0]:b[0], a[1]:b[1], a[2]:b[2]] = True
        if not np.array_equal(active, valid):
            bad = np.argwhere(active != valid)[0]
            fail(f"{e['name']}: activity differs from validity first at {tuple(bad + lo)}: active={active[tuple(bad)]}")
        if not np.array_equal(got[valid].view(np.uint32), want[valid].view(np.uint32)):
            bad = np.argwhere(valid & (got.view(np.uint32) != want.view(np.uint32)))[0]
            fail(f"{e['name']}: value at {tuple(bad + lo)} is {got[tuple(bad)]!r}, the store has {want[tuple(bad)]!r}")
        if np.any(got[~valid] != 0.0):
            fail(f"{e['name']}: inactive voxels are not the background 0")
        if g.activeVoxelCount() != int(valid.sum()):
            fail(f"{e['name']}: activeVoxelCount {g.activeVoxelCount()} != {int(valid.sum())}")
        idx = np.argwhere(valid)
        bbox = (tuple(int(v) for v in idx.min(0) + lo), tuple(int(v) for v in idx.max(0) + lo))
        if tuple(map(tuple, g.evalActiveVoxelBoundingBox())) != bbox:
            fail(f"{e['name']}: bounding box {g.evalActiveVoxelBoundingBox()} != {bbox}")
        if g.gridClass != e["class"]:
            fail(f"{e['name']}: class {g.gridClass!r} != {e['class']!r}")
        if g["is_saved_as_half_float"] != bool(e.get("half")):
            fail(f"{e['name']}: is_saved_as_half_float is {g['is_saved_as_half_float']}")
        for ijk, xyz in expect["corners"]:
            w = g.transform.indexToWorld(tuple(ijk))
            if max(abs(w[d] - xyz[d]) for d in range(3)) > 1e-3:
                fail(f"{e['name']}: index {ijk} maps to {w}, the survey corner is at {xyz}")
        report["grids"].append({"name": e["name"], "active": int(g.activeVoxelCount()), "bbox": bbox,
                                "class": g.gridClass, "creator": g["creator"]})
    print(json.dumps(report))


main()
