"""The naive floor: the plainest correct program from a mesh file to a Phong PNG on this stack.

What a user would write: `trimesh.load(path, process=False)` and the arrays it gives (a PLY,
an STL and a one-object OBJ load as a Trimesh; no `force`, no scene conversion), and for an
STL trimesh's own `merge_vertices()`, since its corners are separate nodes and the viewer's
normals are averaged over shared nodes. Then node normals by one bincount pass per component
over the corner columns (area weighted: the unnormalised cross products), an EGL context, one
Phong draw (the lecture's model per pixel, two-sided), an RGB read-back and Pillow at zlib
level 1. No framework, no checks: what `viewer shot` is measured against.

SAMPLES 0 (default): one single-sampled colour and depth buffer, one directional light (the
key light over the eye's right shoulder: what the bench gives `viewer shot` too). SAMPLES 4:
what `viewer shot MESH` does by default: multisampled colour and depth renderbuffers, one
resolve into a single-sampled buffer, and the default light kit (key, and the fill at a third
of it from the lower left: docs/scene.md). `import trimesh` also imports networkx and scipy
where they are installed (its graph and sparse helpers, which this load never uses: 0.2 s
more each); they are hidden, so the floor is the same program whatever else the environment
holds. The `# stage:` comments mark where benchmarks/yardstick_stages.py times each part;
tests/test_yardstick.py keeps this program plain (no step a naive script does not need).
usage: python bare_cold.py MESH OUT.png WIDTH HEIGHT [SAMPLES]
"""

import math
import sys

sys.modules.update(dict.fromkeys(("networkx", "scipy"), None))  # import them: ImportError

# stage: import
import moderngl  # noqa: E402
import numpy as np  # noqa: E402
import trimesh  # noqa: E402
from PIL import Image  # noqa: E402

path, out, w, h = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
samples = int(sys.argv[5]) if len(sys.argv) > 5 else 0
# stage: load
mesh = trimesh.load(path, process=False)
if path.lower().endswith(".stl"):
    mesh.merge_vertices()
v, f = np.asarray(mesh.vertices, np.float32), mesh.faces
# stage: normals
X, Y, Z = (np.ascontiguousarray(v[:, k]) for k in range(3))
f0, f1, f2 = (np.ascontiguousarray(f[:, k]) for k in range(3))
ux, uy, uz = X[f1] - X[f0], Y[f1] - Y[f0], Z[f1] - Z[f0]
vx, vy, vz = X[f2] - X[f0], Y[f2] - Y[f0], Z[f2] - Z[f0]
nn = np.empty_like(v)
n = len(v)
for k, cn in enumerate((uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx)):
    nn[:, k] = np.bincount(f0, cn, n) + np.bincount(f1, cn, n) + np.bincount(f2, cn, n)
nn /= np.linalg.norm(nn, axis=1, keepdims=True)
# stage: framing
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
# stage: context
ctx = moderngl.create_context(standalone=True, backend="egl", require=330)
# stage: compile
# Towards each light (minus its travel direction, eye coordinates = world here) and its
# intensity: the key (travel -1,-1,-1), with the default kit the fill (travel 2,1,-1) at 1/3.
lights = "L0 = vec3(0.57735027); const float I0 = 1.0"
if samples:
    lights += ", I1 = 1.0 / 3.0; const vec3 L1 = vec3(-0.81649658, -0.40824829, 0.40824829)"
prog = ctx.program(
    vertex_shader="""#version 330
in vec3 p; in vec3 n; uniform mat4 mvp; out vec3 vp; out vec3 vn;
void main() { vp = p; vn = n; gl_Position = mvp * vec4(p, 1.0); }""",
    fragment_shader="""#version 330
in vec3 vp; in vec3 vn; uniform vec3 eye; out vec4 color;
const vec3 Cd = vec3(0.8, 0.30196, 0.2), Ca = vec3(0.8, 0.3, 0.2), """
    + lights
    + """;
vec3 light(vec3 N, vec3 V, vec3 L, float Ii) {
    float nl = dot(N, L);
    if (nl > 0.0) return Ii * (0.7 * Cd * nl + 0.5 * pow(max(dot(2.0 * nl * N - L, V), 0.0), 32.0));
    return vec3(0.0);
}
void main() {
    vec3 N = normalize(gl_FrontFacing ? vn : -vn), V = normalize(eye - vp);
    vec3 I = 0.1 * Ca + light(N, V, L0, I0);
"""
    + ("    I += light(N, V, L1, I1);\n" if samples else "")
    + """    color = vec4(clamp(I, 0.0, 1.0), 1.0);
}""",
)
prog["mvp"].write(mvp.T.astype("f4").tobytes())
prog["eye"].value = (0.0, 0.0, d)
# stage: upload
vao = ctx.vertex_array(
    prog,
    [(ctx.buffer(v - c), "3f", "p"), (ctx.buffer(nn), "3f", "n")],
    index_buffer=ctx.buffer(f.astype("u4")),
    index_element_size=4,
)
# stage: draw
fbo = ctx.framebuffer(
    [ctx.renderbuffer((w, h), samples=samples)], ctx.depth_renderbuffer((w, h), samples=samples)
)
fbo.use()
fbo.clear(0, 0, 0, 1)
ctx.enable(moderngl.DEPTH_TEST)
vao.render()
if samples:  # one resolve into a single-sampled buffer
    resolved = ctx.framebuffer([ctx.renderbuffer((w, h))])
    ctx.copy_framebuffer(resolved, fbo)
    fbo = resolved
# stage: read
img = np.frombuffer(fbo.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
# stage: encode
Image.fromarray(img).save(out, compress_level=1)
