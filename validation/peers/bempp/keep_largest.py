"""Keep the largest connected piece of a triangle surface (binary or ASCII STL in, binary STL out).

A voxel model's marching surface can carry a few isolated blobs of a handful of voxels
(single solid voxels next to the head in a CT or a voxelised STL); they are far below the
BEM's mesh size and only make its remeshing fail, so the BEM peer solves the largest piece.
Pieces are connected through shared vertices (vertices are merged exactly, as the marching
surface writes them); the script says what it dropped so nothing is removed silently.

Usage: python3 keep_largest.py IN.stl OUT.stl
"""

import sys

import meshio
import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components


def main(src, dst):
    mesh = meshio.read(src)
    tri = np.concatenate([c.data for c in mesh.cells if c.type == "triangle"])
    pts, inverse = np.unique(mesh.points, axis=0, return_inverse=True)
    tri = inverse.reshape(-1)[tri]
    n = len(pts)
    edges = np.concatenate([tri[:, [0, 1]], tri[:, [1, 2]], tri[:, [2, 0]]])
    graph = coo_matrix((np.ones(len(edges)), (edges[:, 0], edges[:, 1])), shape=(n, n))
    count, label = connected_components(graph, directed=False)
    tri_label = label[tri[:, 0]]
    sizes = np.bincount(tri_label, minlength=count)
    keep = int(np.argmax(sizes))
    dropped = sorted(int(s) for i, s in enumerate(sizes) if i != keep and s > 0)
    kept = tri[tri_label == keep]
    used, compact = np.unique(kept, return_inverse=True)
    out = meshio.Mesh(pts[used], [("triangle", compact.reshape(-1, 3))])
    meshio.write(dst, out, file_format="stl", binary=True)
    print(
        f"{src}: {count} pieces; kept {len(kept)} triangles, dropped {len(dropped)} pieces "
        f"of {dropped} triangles",
        file=sys.stderr,
    )


if __name__ == "__main__":
    if len(sys.argv) != 3:
        sys.exit("usage: keep_largest.py IN.stl OUT.stl")
    main(sys.argv[1], sys.argv[2])
