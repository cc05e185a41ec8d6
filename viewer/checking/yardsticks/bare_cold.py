"""The naive floor: the fastest plain program from a mesh file to a Phong PNG on this stack.

trimesh load with process=False (no merge, no repair), float32 arrays from the start (no
float64 copies), one bincount pass per normal component over the corner columns (area
weighted: the unnormalised cross products, the cheapest mean), EGL context, one Phong draw
(the lecture's model per pixel, two-sided, one directional light over the eye's shoulder),
Pillow PNG at zlib level 1. No framework, no checks: what `viewer shot` is measured against.
`import trimesh` also imports networkx and scipy where they are installed (its graph and
sparse helpers, which a load with process=False never uses: 0.2 s more each); they are hidden
here, so that the floor is the same program whatever else the environment holds.
usage: python bare_cold.py MESH OUT.png WIDTH HEIGHT
"""

import math
import sys

sys.modules.update(dict.fromkeys(("networkx", "scipy"), None))  # import them: ImportError

import moderngl  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from PIL import Image  # noqa: E402

path, out, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
mesh = trimesh.load(path, force="mesh", process=False)
v, f = np.asarray(mesh.vertices, np.float32), mesh.faces
X, Y, Z = (np.ascontiguousarray(v[:, k]) for k in range(3))
f0, f1, f2 = (np.ascontiguousarray(f[:, k]) for k in range(3))
ux, uy, uz = X[f1] - X[f0], Y[f1] - Y[f0], Z[f1] - Z[f0]
vx, vy, vz = X[f2] - X[f0], Y[f2] - Y[f0], Z[f2] - Z[f0]
nn = np.empty_like(v)
n = len(v)
for k, cn in enumerate((uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)):
    nn[:, k] = np.bincount(f0, cn, n) + np.bincount(f1, cn, n) + np.bincount(f2, cn, n)
nn /= np.linalg.norm(nn, axis=1, keepdims=True)
lo, hi = np.array([X.min(), Y.min(), Z.min()]), np.array([X.max(), Y.max(), Z.max()])
c = ((lo + hi) / 2).astype(np.float32)
r = float(np.sqrt(((v - c) ** 2).sum(1).max()))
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
    [(ctx.buffer(v - c), "3f", "p"), (ctx.buffer(nn), "3f", "n")],
    index_buffer=ctx.buffer(f.astype("u4")),
    index_element_size=4,
)
fbo = ctx.framebuffer([ctx.renderbuffer((w, h))], ctx.depth_renderbuffer((w, h)))
fbo.use()
fbo.clear(0, 0, 0, 1)
ctx.enable(moderngl.DEPTH_TEST)
vao.render()
img = np.frombuffer(fbo.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
Image.fromarray(img).save(out, compress_level=1)
