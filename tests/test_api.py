"""Library use: one call (`viewer.render`) and a `Renderer` that keeps its context, programs
and uploads across many scenes and frames; `import viewer` stays light; package data is
found through importlib.resources (so a non-editable install works from any folder)."""

from __future__ import annotations

import dataclasses
import subprocess
import sys
from importlib.resources import files
from pathlib import Path

import numpy as np
import pytest
from datapaths import MESHES

import viewer
from viewer.errors import SceneError, ViewerError
from viewer.rendering.frame import resolve_frame, resolved_scene
from viewer.scene.overrides import apply_overrides
from viewer.scene.spec import tomllib

SMALL = dict(size=(64, 48), samples=0)


def test_import_viewer_is_light():
    code = (
        "import sys, viewer; s = viewer.load(None); "
        "print(sorted(m for m in ('glfw', 'moderngl', 'trimesh', 'PIL') if m in sys.modules))"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "[]"
    # Rendering brings in moderngl and trimesh, never glfw (the window's library).
    code = (
        "import sys, viewer; viewer.render(size=(8, 8), samples=0); "
        "print('glfw' in sys.modules, 'moderngl' in sys.modules)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "False True"


def test_render_one_call_returns_uint8_rows_top_first(renderer):
    img = viewer.render(
        MESHES / "torus.STL", shading="flat", size=(80, 60), samples=0, backend="egl"
    )
    assert img.shape == (60, 80, 3) and img.dtype == np.uint8 and img.flags.c_contiguous
    assert 0.05 < (img.max(axis=2) > 0).mean() < 0.95
    # The same as a kept renderer (same context kind, same pixels), with a str path too.
    again = renderer.render(str(MESHES / "torus.STL"), shading="flat", size=(80, 60), samples=0)
    assert int(np.abs(img.astype(int) - again).max()) == 0


def test_render_accepts_scene_path_mesh_and_nothing(renderer, tmp_path):
    default = files("viewer.assets").joinpath("default.toml").read_text()
    (tmp_path / "s.toml").write_text(
        default.replace("width = 800", "width = 40")
        .replace("height = 600", "height = 30")
        .replace("samples = 4", "samples = 0")
        .replace(
            'path = "default.ply"', f'path = "{files("viewer.assets").joinpath("default.ply")}"'
        )
    )
    a = renderer.render(tmp_path / "s.toml")
    b = renderer.render(viewer.load_scene(tmp_path / "s.toml"))
    c = renderer.render(None, size=(40, 30), samples=0)  # the built-in default scene
    d = renderer.render(
        Path(str(files("viewer.assets").joinpath("default.ply"))), size=(40, 30), samples=0
    )  # bare mesh: default material and light
    assert a.shape == (30, 40, 3) and (a.max(axis=2) > 0).mean() > 0.2
    assert np.array_equal(a, b) and np.array_equal(a, c)
    assert np.array_equal(a.max(axis=2) > 0, d.max(axis=2) > 0)  # same framing
    assert not np.array_equal(a, d)  # but one light instead of two


def test_background_none_gives_rgba(renderer):
    img = renderer.render(None, background=None, **SMALL)
    assert img.shape == (48, 64, 4) and img[0, 0, 3] == 0
    opaque = renderer.render(None, **SMALL)
    covered = opaque.max(axis=2) > 0
    assert 0.2 < (img[..., 3] == 255).mean() and (img[..., 3][~covered] < 255).all()


def test_overrides_match_the_scene_keys(renderer, tmp_path):
    (tmp_path / "s.toml").write_text(
        '[camera]\neye = [0, 1, 6]\nfov = 25\n[render]\nshading = "gouraud"\nwidth = 64\n'
        "height = 48\nsamples = 0\n"
    )
    (tmp_path / "base.toml").write_text("")
    base = tmp_path / "base.toml"
    from_file = renderer.render(tmp_path / "s.toml")
    from_flags = renderer.render(base, shading="gouraud", eye=(0, 1, 6), fov=25, **SMALL)
    assert (from_file.max(axis=2) > 0).mean() > 0.1
    assert np.array_equal(from_file, from_flags)
    other = renderer.render(base, shading="flat", eye=(0, 1, 6), fov=25, **SMALL)
    assert np.abs(other.astype(int) - from_file).max() > 5  # the shading override took


def test_renderer_reuses_context_programs_and_uploads(renderer):
    with viewer.Renderer(ctx=renderer.ctx) as r:  # fresh caches on the shared context
        scenes = [viewer.load(None), viewer.load(MESHES / "torus.STL")]
        for s in scenes:
            for m in ("flat", "gouraud", "phong"):
                r.render(s, shading=m, **SMALL)
        compiled = list(r.programs.compiled)
        assert len(compiled) == len(set(compiled)) >= 3  # each variant once
        n_geo = len(r.geometry_cache)
        assert n_geo == 2
        # Many frames of one scene: a camera orbit. Nothing new is compiled or loaded.
        s = apply_overrides(scenes[1], shading="phong", size=(64, 48), samples=0)
        loaded = r.load(s)
        base = resolve_frame(s, loaded)
        frames = []
        for k in range(12):
            a = 2 * np.pi * k / 12
            eye = loaded.centre + 3 * loaded.radius * np.array([np.sin(a), 0.3, np.cos(a)])
            cam = dataclasses.replace(s.camera, eye=tuple(eye))
            view = resolve_frame(dataclasses.replace(s, camera=cam), loaded).view
            frames.append(r.render(s, frame=dataclasses.replace(base, view=view)))
        for m in ("flat", "gouraud", "phong"):
            r.render(scenes[0], shading=m, **SMALL)
        assert r.programs.compiled == compiled
        assert len(r.geometry_cache) == n_geo
        assert len({f.tobytes() for f in frames}) == 12  # every frame differs
        # The same frame twice: the same pixels.
        assert np.array_equal(
            frames[0],
            r.render(
                s,
                frame=dataclasses.replace(
                    base,
                    view=resolve_frame(
                        dataclasses.replace(
                            s,
                            camera=dataclasses.replace(
                                s.camera,
                                eye=tuple(
                                    loaded.centre + 3 * loaded.radius * np.array([0, 0.3, 1])
                                ),
                            ),
                        ),
                        loaded,
                    ).view,
                ),
            ),
        )


def test_library_errors_are_viewer_errors(renderer, tmp_path):
    with pytest.raises(SceneError, match="no such mesh file"):
        renderer.render(tmp_path / "missing.ply")
    with pytest.raises(SceneError, match="shading"):
        renderer.render(None, shading="smooth")
    with pytest.raises(SceneError, match="size"):
        renderer.render(None, size=(0, 10))
    with pytest.raises(SceneError, match="samples: 8 is not supported"):
        renderer.render(None, samples=8)
    with pytest.raises(SceneError, match="eye equals target"):
        renderer.render(None, eye=(1, 1, 1), target=(1, 1, 1))
    (tmp_path / "s.toml").write_text("[render]\nsamples = 8\n")
    with pytest.raises(SceneError, match=rf"^{tmp_path}/s\.toml: render\.samples: 8"):
        renderer.render(tmp_path / "s.toml")
    assert issubclass(SceneError, ViewerError)


def test_resolved_scene_rerenders_identically(renderer):
    s = apply_overrides(viewer.load(None), eye=(1.0, 2.0, 5.0), **SMALL)
    loaded = renderer.load(s)
    frame = resolve_frame(s, loaded, "gouraud")
    a = renderer.render(s, frame=frame)
    explicit = resolved_scene(s, frame)
    assert explicit.lights == frame.lights and explicit.camera.near == frame.view.near
    assert np.array_equal(a, renderer.render(explicit))


# --------------------------------------------------------------------------- package data


def test_package_data_resolves_through_importlib_resources():
    shaders = files("viewer.shaders")
    for name in (
        "lighting.glsl",
        "common.glsl",
        "flat.vert",
        "flat.geom",
        "flat.frag",
        "gouraud.vert",
        "gouraud.frag",
        "phong.vert",
        "phong.frag",
    ):
        assert shaders.joinpath(name).read_text().lstrip().startswith(("#", "//", "/*")), name
    assets = files("viewer.assets")
    assert (
        tomllib.loads(assets.joinpath("default.toml").read_text())["mesh"]["path"] == "default.ply"
    )
    assert assets.joinpath("default.ply").read_bytes()[:3] == b"ply"
    assert assets.joinpath("DejaVuSans.ttf").read_bytes()[:4] == b"\x00\x01\x00\x00"


def test_renders_from_another_working_directory(tmp_path):
    code = "import viewer; print(viewer.render(size=(16, 12), samples=0).shape)"
    r = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, cwd=tmp_path, timeout=60
    )
    assert r.returncode == 0, r.stderr
    assert r.stdout.strip() == "(12, 16, 3)"


def test_two_renderers_in_one_process_each_draw_into_their_own_context(renderer):
    other = viewer.Renderer(backend="egl")
    a = other.render(None, **SMALL)
    b = renderer.render(None, **SMALL)
    c = other.render(None, shading="flat", **SMALL)
    other.release()  # releases the context it made, and only that one
    assert type(other.ctx.mglo).__name__ == "InvalidObject"  # no context leaks per render()
    assert renderer.ctx.error == "GL_NO_ERROR"
    d = renderer.render(None, shading="flat", **SMALL)
    assert np.array_equal(a, b) and np.array_equal(c, d) and not np.array_equal(a, c)
