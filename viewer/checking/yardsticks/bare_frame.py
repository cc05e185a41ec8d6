"""Bare steady-frame yardstick: each method in the fewest lines moderngl allows.

Each honours the lecture's definition: flat evaluates the model once per cell (geometry
stage, cell centre, cell normal), Gouraud once per node for both sides (interpolated,
clamped per pixel), Phong once per pixel (interpolated node normal, renormalised). One
directional light, two-sided, MSAA off. Prints {"flat": ms, ...}: median wall time of a
frame (clear, draw, ctx.finish()) re-rendered after warm-up.
usage: python bare_frame.py MESH WIDTH HEIGHT [REPEATS]
"""

import json
import math
import statistics
import sys
import time

import moderngl
import numpy as np
import trimesh

MODEL = """
const vec3 L = vec3(0.57735027), Cd = vec3(0.8, 0.30196, 0.2), Ca = vec3(0.8, 0.3, 0.2);
uniform vec3 eye;
vec3 model(vec3 P, vec3 N) {
    float nl = dot(N, L);
    vec3 I = 0.1 * Ca;
    if (nl > 0.0)
        I += 0.7 * Cd * nl + 0.5 * pow(max(dot(2.0 * nl * N - L, normalize(eye - P)), 0.0), 32.0);
    return I;
}
"""
# The same model with the scene's numbers as uniforms, as a viewer that takes any material
# must have them: separates what constant folding buys from any overhead of ours.
MODEL_UNIFORMS = (
    MODEL.replace(
        "const vec3 L = vec3(0.57735027), Cd = vec3(0.8, 0.30196, 0.2), Ca = vec3(0.8, 0.3, 0.2);",
        "uniform vec3 L, Cd, Ca; uniform float ka, kd, ks, shin;",
    )
    .replace("0.1 * Ca", "ka * Ca")
    .replace("0.7 * Cd", "kd * Cd")
    .replace("0.5 * pow", "ks * pow")
    .replace("0.0), 32.0)", "0.0), shin)")
)
UNIFORMS = {
    "L": (0.57735027,) * 3,
    "Cd": (0.8, 0.30196, 0.2),
    "Ca": (0.8, 0.3, 0.2),
    "ka": 0.1,
    "kd": 0.7,
    "ks": 0.5,
    "shin": 32.0,
}
H = "#version 330\n"


def shaders(MODEL: str) -> dict:
    return {
        "flat": {
            "vertex_shader": H + "in vec3 p; uniform mat4 mvp; out vec3 gp;"
            "void main() { gp = p; gl_Position = mvp * vec4(p, 1.0); }",
            "geometry_shader": H
            + "layout(triangles) in; layout(triangle_strip, max_vertices = 3) out;"
            "in vec3 gp[]; flat out vec3 I;"
            + MODEL
            + """
void main() {
    vec3 N = normalize(cross(gp[1] - gp[0], gp[2] - gp[0]));
    mat3 s = mat3(gl_in[0].gl_Position.xyw, gl_in[1].gl_Position.xyw, gl_in[2].gl_Position.xyw);
    vec3 c = model((gp[0] + gp[1] + gp[2]) / 3.0, determinant(s) < 0.0 ? -N : N);
    for (int i = 0; i < 3; ++i) { I = c; gl_Position = gl_in[i].gl_Position; EmitVertex(); }
}""",
            "fragment_shader": H
            + "flat in vec3 I; out vec4 o; void main() { o = vec4(clamp(I, 0.0, 1.0), 1.0); }",
        },
        "gouraud": {
            "vertex_shader": H
            + "in vec3 p; in vec3 n; uniform mat4 mvp; out vec3 If; out vec3 Ib;"
            + MODEL
            + "void main() { If = model(p, n); Ib = model(p, -n); "
            "gl_Position = mvp * vec4(p, 1.0); }",
            "fragment_shader": H + "in vec3 If; in vec3 Ib; out vec4 o;"
            "void main() { o = vec4(clamp(gl_FrontFacing ? If : Ib, 0.0, 1.0), 1.0); }",
        },
        "phong": {
            "vertex_shader": H + "in vec3 p; in vec3 n; uniform mat4 mvp; out vec3 vp; out vec3 vn;"
            "void main() { vp = p; vn = n; gl_Position = mvp * vec4(p, 1.0); }",
            "fragment_shader": H
            + "in vec3 vp; in vec3 vn; out vec4 o;"
            + MODEL
            + "void main() { o = vec4(clamp(model(vp, normalize(gl_FrontFacing ? vn : -vn)), "
            "0.0, 1.0), 1.0); }",
        },
    }


SHADERS = shaders(MODEL)


def look_at(eye: np.ndarray, target: np.ndarray, up: np.ndarray) -> np.ndarray:
    f = target - eye
    f = f / np.linalg.norm(f)
    s = np.cross(f, up)
    s = s / np.linalg.norm(s)
    u = np.cross(s, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = s, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


def build(
    path: str,
    w: int,
    h: int,
    ctx,
    uniforms: bool = False,
    mesh: tuple | None = None,
) -> dict:
    """{method: frame(eye=None, read=False)}: each call clears, draws the mesh and waits
    (ctx.finish()); `eye` (relative to the centre) moves the camera first, as an orbit does;
    `read` reads the RGB pixels back (rows flipped), as a screenshot does. `mesh`: (nodes,
    cells) to draw instead of the file's, e.g. in another viewer's cell order."""
    if mesh is None:
        tm = trimesh.load(path, force="mesh", process=False)
        v, f = np.asarray(tm.vertices, "f8"), np.asarray(tm.faces, "i8")
    else:
        v, f = np.asarray(mesh[0], "f8"), np.asarray(mesh[1], "i8")
    cn = np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]])
    cn /= np.linalg.norm(cn, axis=1, keepdims=True)
    nn = np.stack([np.bincount(f.ravel(), np.repeat(cn[:, k], 3), len(v)) for k in range(3)], 1)
    nn /= np.linalg.norm(nn, axis=1, keepdims=True)
    c = (v.min(0) + v.max(0)) / 2
    r = np.sqrt(((v - c) ** 2).sum(1).max())
    half = min(math.radians(15.0), math.atan(math.tan(math.radians(15.0)) * w / h))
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
    mvp = proj @ np.array([[1, 0, 0, 0], [0, 1, 0, 0], [0, 0, 1, -d], [0, 0, 0, 1.0]])
    pos, nor = ctx.buffer((v - c).astype("f4")), ctx.buffer(nn.astype("f4"))
    idx = ctx.buffer(f.astype("u4"))
    fbo = ctx.framebuffer([ctx.renderbuffer((w, h))], ctx.depth_renderbuffer((w, h)))
    frames = {}
    for method, src in (shaders(MODEL_UNIFORMS) if uniforms else SHADERS).items():
        prog = ctx.program(**src)
        for k, val in UNIFORMS.items():
            if uniforms and k in prog:
                prog[k].value = val
        prog["mvp"].write(mvp.T.astype("f4").tobytes())
        prog["eye"].value = (0.0, 0.0, d)
        attrs = [(pos, "3f", "p")] + ([(nor, "3f", "n")] if method != "flat" else [])
        vao = ctx.vertex_array(prog, attrs, index_buffer=idx, index_element_size=4)

        def frame(eye=None, read=False, vao=vao, prog=prog):
            if eye is not None:  # the direction from the centre; the framed distance
                e = np.asarray(eye, "f8") * (d / np.linalg.norm(eye))
                m = proj @ look_at(e, np.zeros(3), np.array([0.0, 1.0, 0.0]))
                prog["mvp"].write(m.T.astype("f4").tobytes())
                prog["eye"].value = tuple(e)
            fbo.use()
            ctx.enable(moderngl.DEPTH_TEST)
            ctx.disable(moderngl.CULL_FACE)
            fbo.clear(0, 0, 0, 1)
            vao.render()
            if read:
                return np.frombuffer(fbo.read(components=3), np.uint8).reshape(h, w, 3)[::-1]
            ctx.finish()
            return None

        frames[method] = frame
    frames["fbo"] = fbo
    return frames


if __name__ == "__main__":
    path, w, h = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
    repeats = int(sys.argv[4]) if len(sys.argv) > 4 else 7
    frames = build(path, w, h, moderngl.create_context(standalone=True, backend="egl", require=330))
    out = {}
    for method in SHADERS:
        times = []
        for _i in range(repeats + 1):
            t0 = time.perf_counter()
            frames[method]()
            times.append(time.perf_counter() - t0)
        out[method] = 1000 * statistics.median(times[1:])
    print(json.dumps(out))
