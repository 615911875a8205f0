#!/usr/bin/env python3
"""Writes the Cornell box's meshes under scenes/meshes/: the five walls as
OBJ files and the two blocks as PLY (the tall one binary little endian, the
short one ASCII). Every face is counter-clockwise seen from the side it
faces (the inside of the room; the outside of a block). Run from the
repository root; the files are committed, so this documents how they were made."""
import math, struct

def quad(a, b, c, d):
    return [a, b, c, d]

def write_obj(path, quads):
    with open(path, "w") as f:
        f.write("# written by scripts/make-cornell-box.py\n")
        for q in quads:
            for v in q:
                f.write("v %g %g %g\n" % v)
        for i in range(len(quads)):
            b = 4 * i
            f.write("f %d %d %d %d\n" % (b + 1, b + 2, b + 3, b + 4))

def block(cx, cz, half, height, angle_deg):
    """An axis-rotated box standing on the floor (y = -1), faces outward."""
    a = math.radians(angle_deg)
    def p(x, y, z):
        xr = x * math.cos(a) + z * math.sin(a)
        zr = -x * math.sin(a) + z * math.cos(a)
        return (round(cx + xr, 6), round(y, 6), round(cz + zr, 6))
    y0, y1 = -1.0, -1.0 + height
    h = half
    c = [p(-h, y0, -h), p(h, y0, -h), p(h, y0, h), p(-h, y0, h),
         p(-h, y1, -h), p(h, y1, -h), p(h, y1, h), p(-h, y1, h)]
    faces = [
        (4, 7, 6, 5),  # top, +y
        (0, 1, 2, 3),  # bottom, -y
        (3, 2, 6, 7),  # +z
        (1, 0, 4, 5),  # -z
        (2, 1, 5, 6),  # +x
        (0, 3, 7, 4),  # -x
    ]
    return c, faces

def write_ply(path, verts, faces, binary):
    header = "ply\nformat %s 1.0\ncomment written by scripts/make-cornell-box.py\n" % (
        "binary_little_endian" if binary else "ascii")
    header += "element vertex %d\nproperty float x\nproperty float y\nproperty float z\n" % len(verts)
    header += "element face %d\nproperty list uchar int vertex_indices\nend_header\n" % len(faces)
    with open(path, "wb") as f:
        f.write(header.encode())
        if binary:
            for v in verts:
                f.write(struct.pack("<3f", *v))
            for face in faces:
                f.write(struct.pack("<B4i", 4, *face))
        else:
            for v in verts:
                f.write(("%g %g %g\n" % v).encode())
            for face in faces:
                f.write(("4 %d %d %d %d\n" % face).encode())

write_obj("scenes/meshes/cbox-floor.obj", [quad((-1, -1, -1), (-1, -1, 1), (1, -1, 1), (1, -1, -1))])
write_obj("scenes/meshes/cbox-ceiling.obj", [quad((-1, 1, -1), (1, 1, -1), (1, 1, 1), (-1, 1, 1))])
write_obj("scenes/meshes/cbox-back.obj", [quad((-1, -1, -1), (1, -1, -1), (1, 1, -1), (-1, 1, -1))])
write_obj("scenes/meshes/cbox-left.obj", [quad((-1, -1, -1), (-1, 1, -1), (-1, 1, 1), (-1, -1, 1))])
write_obj("scenes/meshes/cbox-right.obj", [quad((1, -1, -1), (1, -1, 1), (1, 1, 1), (1, 1, -1))])
v, f = block(-0.33, -0.3, 0.3, 1.2, 17.0)
write_ply("scenes/meshes/cbox-tall-block.ply", v, f, binary=True)
v, f = block(0.35, 0.35, 0.3, 0.6, -17.0)
write_ply("scenes/meshes/cbox-short-block.ply", v, f, binary=False)
