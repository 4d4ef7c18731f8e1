#!/usr/bin/env python3
"""Writes examples/meshes/cube_stack.obj: the outer surface of a stepped pyramid of 21
cubes of side C (a 4 x 4 layer, a 2 x 2 layer centred on it, one cube centred on top), as
one closed quad mesh with shared vertices (paper Fig. 11). Every face is a quad on one
grid in x and y, so that the walls and the treads meet vertex to vertex (no T-junctions).
The mesh is star-convex from (2C, 2C, C/2), the point its scenario gives as centre.

Usage: python3 scripts/make_cube_stack.py [C]   (default 0.3 m)"""
import sys

C = float(sys.argv[1]) if len(sys.argv) > 1 else 0.3
layers = [(0.0, 4.0), (1.0, 3.0), (1.5, 2.5)]  # [lo, hi] in x and y, in cubes, per layer
grid = sorted({v for lo, hi in layers for v in (lo, hi)})

verts, index, faces = [], {}, []


def vid(x, y, z):
    key = (x, y, z)
    if key not in index:
        index[key] = len(verts)
        verts.append(key)
    return index[key] + 1


def quad(a, b, c, d):
    faces.append([vid(*a), vid(*b), vid(*c), vid(*d)])


def cells(lo, hi):
    g = [v for v in grid if lo <= v <= hi]
    return list(zip(g, g[1:]))


def inside(x, y, layer):
    lo, hi = layers[layer]
    return lo <= x <= hi and lo <= y <= hi


# Bottom (facing down), then each layer's treads (facing up) and walls (facing out).
for x0, x1 in cells(*layers[0]):
    for y0, y1 in cells(*layers[0]):
        quad((x0, y0, 0), (x0, y1, 0), (x1, y1, 0), (x1, y0, 0))
for k, (lo, hi) in enumerate(layers):
    z0, z1 = float(k), float(k + 1)
    for x0, x1 in cells(lo, hi):
        for y0, y1 in cells(lo, hi):
            cx, cy = 0.5 * (x0 + x1), 0.5 * (y0 + y1)
            if k + 1 < len(layers) and inside(cx, cy, k + 1):
                continue
            quad((x0, y0, z1), (x1, y0, z1), (x1, y1, z1), (x0, y1, z1))
    for a0, a1 in cells(lo, hi):
        quad((a0, lo, z0), (a1, lo, z0), (a1, lo, z1), (a0, lo, z1))  # y = lo, facing -y
        quad((a1, hi, z0), (a0, hi, z0), (a0, hi, z1), (a1, hi, z1))  # y = hi, facing +y
        quad((lo, a1, z0), (lo, a0, z0), (lo, a0, z1), (lo, a1, z1))  # x = lo, facing -x
        quad((hi, a0, z0), (hi, a1, z0), (hi, a1, z1), (hi, a0, z1))  # x = hi, facing +x

with open("examples/meshes/cube_stack.obj", "w") as f:
    f.write("# A stepped pyramid of 21 cubes of side %g m (scripts/make_cube_stack.py)\n" % C)
    for x, y, z in verts:
        f.write("v %.6f %.6f %.6f\n" % (x * C, y * C, z * C))
    for q in faces:
        f.write("f %s\n" % " ".join(map(str, q)))
print(len(verts), "vertices,", len(faces), "quads")
