"""Compile GLSL as GLSL ES 3.00 in a Mesa GLES 3 context (EGL, surfaceless), in its own
process (tests/test_transparency.py runs it: a GLES context made current in pytest's process
would take the thread from the renderer's). stdin: JSON [[name, "vert"|"frag", source]];
stdout: JSON {name: [compiled, log]}."""

from __future__ import annotations

import ctypes
import json
import sys


def main() -> None:
    egl = ctypes.CDLL("libEGL.so.1")
    gl = ctypes.CDLL("libGLESv2.so.2")
    P = ctypes.c_void_p
    egl.eglGetProcAddress.restype = P
    egl.eglGetProcAddress.argtypes = [ctypes.c_char_p]
    get_platform = ctypes.CFUNCTYPE(P, ctypes.c_uint, P, P)(
        egl.eglGetProcAddress(b"eglGetPlatformDisplayEXT")
    )
    dpy = get_platform(0x31DD, None, None)  # EGL_PLATFORM_SURFACELESS_MESA
    egl.eglInitialize.argtypes = [P, P, P]
    assert egl.eglInitialize(dpy, None, None)
    egl.eglBindAPI(0x30A0)
    attrs = (ctypes.c_int * 5)(0x3040, 0x40, 0x3033, 0, 0x3038)  # ES3, any surface
    cfg = P()
    n = ctypes.c_int()
    egl.eglChooseConfig.argtypes = [P, P, P, ctypes.c_int, P]
    assert egl.eglChooseConfig(dpy, attrs, ctypes.byref(cfg), 1, ctypes.byref(n)) and n.value
    egl.eglCreateContext.restype = P
    egl.eglCreateContext.argtypes = [P, P, P, P]
    cattrs = (ctypes.c_int * 3)(0x3098, 3, 0x3038)
    ctx = egl.eglCreateContext(dpy, cfg, None, cattrs)
    egl.eglMakeCurrent.argtypes = [P, P, P, P]
    assert egl.eglMakeCurrent(dpy, None, None, ctx)
    gl.glCreateShader.restype = ctypes.c_uint
    out = {}
    for name, stage, src in json.load(sys.stdin):
        sh = gl.glCreateShader(0x8B31 if stage == "vert" else 0x8B30)
        b = ctypes.c_char_p(src.encode())
        gl.glShaderSource(sh, 1, ctypes.byref(b), None)
        gl.glCompileShader(sh)
        ok = ctypes.c_int()
        gl.glGetShaderiv(sh, 0x8B81, ctypes.byref(ok))
        log = ctypes.create_string_buffer(8192)
        gl.glGetShaderInfoLog(sh, 8192, None, log)
        out[name] = [bool(ok.value), log.value.decode(errors="replace")]
    print(json.dumps(out))


if __name__ == "__main__":
    main()
