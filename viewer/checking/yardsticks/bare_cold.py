"""Bare cold yardstick: the fewest lines moderngl allows from a mesh file to a Phong PNG.

trimesh load, numpy node normals, EGL context, one Phong draw (the lecture's model per
pixel, two-sided, one directional light over the eye's shoulder), PNG. No framework: this is
the limit of the stack that `viewer shot` is measured against.
usage: python bare_cold.py MESH OUT.png WIDTH HEIGHT
"""

import math
import sys

import moderngl
import numpy as np
import trimesh
from PIL import Image

path, out, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
mesh = trimesh.load(path, force="mesh", process=False)
v, f = np.asarray(mesh.vertices, "f8"), np.asarray(mesh.faces, "i8")
cn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
cn /= np.linalg.norm(cn, axis=1, keepdims=True)
nn = np.stack([np.bincount(f.ravel(), np.repeat(cn[:, k], 3), len(v)) for k in range(3)], 1)
nn /= np.linalg.norm(nn, axis=1, keepdims=True)
lo, hi = v.min(0), v.max(0)
c = (lo + hi) / 2
r = np.sqrt(((v - c) ** 2).sum(1).max())
half = math.radians(15.0)
half = min(half, math.atan(math.tan(half) * w / h))
d = 1.05 * r / math.sin(half)
near, far = max(0.99 * (d - r), 1e-4 * 1.01 * (d + r)), 1.01 * (d + r)
t = 1 / math.tan(math.radians(15.0))
proj = np.array(
    [
        [t * h / w, 0, 0, 0],
        [0, t, 0, 0],
        [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)],
        [0, 0, -1, 0],
    ]
)
view = np.eye(4)
view[2, 3] = -d
mvp = proj @ view
ctx = moderngl.create_context(standalone=True, backend="egl", require=330)
prog = ctx.program(
    vertex_shader="""#version 330
in vec3 p; in vec3 n; uniform mat4 mvp; out vec3 vp; out vec3 vn;
void main() { vp = p; vn = n; gl_Position = mvp * vec4(p, 1.0); }""",
    fragment_shader="""#version 330
in vec3 vp; in vec3 vn; uniform vec3 eye; out vec4 color;
const vec3 L = vec3(0.57735027), Cd = vec3(0.8, 0.30196, 0.2), Ca = vec3(0.8, 0.3, 0.2);
void main() {
    vec3 N = normalize(gl_FrontFacing ? vn : -vn), V = normalize(eye - vp);
    float nl = dot(N, L);
    vec3 I = 0.1 * Ca;
    if (nl > 0.0) I += 0.7 * Cd * nl + 0.5 * pow(max(dot(2.0 * nl * N - L, V), 0.0), 32.0);
    color = vec4(clamp(I, 0.0, 1.0), 1.0);
}""",
)
prog["mvp"].write(mvp.T.astype("f4").tobytes())
prog["eye"].value = (0.0, 0.0, d)
vao = ctx.vertex_array(
    prog,
    [(ctx.buffer((v - c).astype("f4")), "3f", "p"), (ctx.buffer(nn.astype("f4")), "3f", "n")],
    index_buffer=ctx.buffer(f.astype("u4")),
    index_element_size=4,
)
fbo = ctx.framebuffer([ctx.renderbuffer((w, h))], ctx.depth_renderbuffer((w, h)))
fbo.use()
fbo.clear(0, 0, 0, 1)
ctx.enable(moderngl.DEPTH_TEST)
vao.render()
img = np.frombuffer(fbo.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
Image.fromarray(img).save(out)
