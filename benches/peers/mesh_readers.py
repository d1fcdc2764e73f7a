"""Checks swarm-bench's OFF and PLY readers against trimesh (OFF) and plyfile (PLY).

For every mesh file given (or, by default, the hand-written fixtures in tests/fixtures/meshes
plus a synthetic folder written by `swarm-bench shapes write`), compares vertex counts, face
counts, triangle counts after fan triangulation and surface areas with what
`swarm-bench shapes info` reports. Exit code 1 on any mismatch.

    python3 -m venv /tmp/peers && /tmp/peers/bin/pip install numpy trimesh plyfile
    cargo build --release --bin swarm-bench
    /tmp/peers/bin/python benches/peers/mesh_readers.py
"""

import glob
import json
import os
import subprocess
import sys
import tempfile

import numpy as np
import plyfile
import trimesh

ROOT = os.path.dirname(os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
BIN = os.path.join(ROOT, "target", "release", "swarm-bench")


def ours(files):
    out = subprocess.run([BIN, "shapes", "info", *files], check=True, capture_output=True, text=True).stdout
    return {r["file"]: r for r in map(json.loads, out.splitlines())}


def fan_area(vertices, faces):
    """(fan triangles, total area) of polygons given as index lists."""
    tris = [(f[0], f[k], f[k + 1]) for f in faces for k in range(1, len(f) - 1)]
    if not tris:
        return 0, 0.0
    t = vertices[np.array(tris)]
    return len(tris), float(0.5 * np.linalg.norm(np.cross(t[:, 1] - t[:, 0], t[:, 2] - t[:, 0]), axis=1).sum())


def peer(path):
    """(vertices, faces, fan triangles, area): PLY decoded by plyfile, OFF by trimesh."""
    if path.endswith(".ply"):
        ply = plyfile.PlyData.read(path)
        v = ply["vertex"]
        vertices = np.stack([np.asarray(v[a], dtype=np.float64) for a in "xyz"], axis=1)
        faces = []
        if "face" in ply:
            names = ply["face"].data.dtype.names
            key = "vertex_indices" if "vertex_indices" in names else "vertex_index"
            faces = [list(map(int, f)) for f in ply["face"][key]]
        tris, area = fan_area(vertices, faces)
        return len(vertices), len(faces), tris, area
    with open(path, "rb") as f:
        data = f.read()
    first = data.split(b"\n", 1)[0].strip()
    if first.startswith(b"OFF") and len(first) > 3:
        # trimesh does not read ModelNet's fused `OFF490 518 0` header; split it as ModelNet users do
        data = b"OFF\n" + data[3:]
    mesh = trimesh.load(trimesh.util.wrap_as_stream(data), file_type="off", process=False)
    return len(mesh.vertices), None, len(mesh.faces), float(np.sum(mesh.area_faces))


def main():
    files = sys.argv[1:]
    tmp = None
    if not files:
        files = sorted(glob.glob(os.path.join(ROOT, "tests", "fixtures", "meshes", "*.off")))
        files += sorted(glob.glob(os.path.join(ROOT, "tests", "fixtures", "meshes", "*.ply")))
        tmp = tempfile.mkdtemp()
        subprocess.run([BIN, "shapes", "write", "--out", tmp, "--train", "4", "--test", "0", "--resolution", "16"], check=True)
        files += sorted(glob.glob(os.path.join(tmp, "*", "train", "*")))
    mine = ours(files)
    bad = 0
    print(f"{'file':<44} {'vertices':>9} {'faces':>6} {'triangles':>14} {'area (ours / peer)':>26}")
    for f in files:
        m = mine[f]
        v, faces, tris, area = peer(f)
        # trimesh keeps degenerate triangles (of zero area); ours skips and counts them
        ok = m["vertices"] == v and m["triangles"] + m["degenerate"] >= tris >= m["triangles"]
        ok = ok and (faces is None or faces == m["faces"]) and abs(m["area"] - area) <= 1e-5 * max(1.0, area)
        bad += not ok
        name = os.path.relpath(f, tmp) if tmp and f.startswith(tmp) else os.path.basename(f)
        tri = f"{m['triangles']}+{m['degenerate']} / {tris}"
        print(f"{name:<44} {v:>9} {m['faces']:>6} {tri:>14} {m['area']:>12.6f} / {area:<12.6f}{'' if ok else '  MISMATCH'}")
    print(f"{len(files) - bad} of {len(files)} files agree")
    sys.exit(1 if bad else 0)


if __name__ == "__main__":
    main()
