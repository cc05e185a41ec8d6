"""`viewer export`: the page drawn by headless Chromium (Debian's `chromium`, WebGL2 through
SwiftShader, driven by playwright) against `viewer shot` of the same scene (viewer.compare),
for flat, Gouraud and Phong with point and directional lights, node colours, a base-colour
texture, MSAA off and on; the page's input; the refusals. One browser for the module.
"""

from __future__ import annotations

import base64
import dataclasses
import io
import json
import os
import re
import shutil
import subprocess
import sys
import zlib
from pathlib import Path

import numpy as np
import pytest
from test_hostile_files import WATCH  # the hostile suite's watch: every file the child opens

import viewer
from viewer.checking.reference import write_ply
from viewer.scene.spec import Light, Material, tomllib

CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")
SIZE = (160, 120)
LIGHTS = [
    Light("point", (2.0, 3.0, 4.0), (0.8, 0.8, 0.8)),
    Light("directional", (-1.0, -0.5, -1.0), (0.4, 0.5, 0.6)),
]
MATERIAL = Material(ka=0.2, kd=0.7, ks=0.5, n=16.0)


def torus(nu: int = 24, nv: int = 12) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A torus (R 1, r 0.4): nodes, cells, UVs (a seamless grid, wrapped)."""
    u, v = np.meshgrid(np.arange(nu) / nu, np.arange(nv) / nv, indexing="ij")
    a, b = 2 * np.pi * u.ravel(), 2 * np.pi * v.ravel()
    nodes = np.stack(
        [(1 + 0.4 * np.cos(b)) * np.cos(a), (1 + 0.4 * np.cos(b)) * np.sin(a), 0.4 * np.sin(b)],
        axis=1,
    )
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    i, j = i.ravel(), j.ravel()
    n00, n10 = i * nv + j, ((i + 1) % nu) * nv + j
    n01, n11 = i * nv + (j + 1) % nv, ((i + 1) % nu) * nv + (j + 1) % nv
    cells = np.concatenate([np.stack([n00, n10, n11], 1), np.stack([n00, n11, n01], 1)])
    return nodes, cells, np.stack([u.ravel(), v.ravel()], axis=1)


def colored_mesh() -> viewer.Mesh:
    nodes, cells, _ = torus()
    colors = 0.5 + 0.5 * np.stack([np.cos(nodes[:, 0]), np.sin(2 * nodes[:, 1]), nodes[:, 2]], 1)
    return viewer.Mesh(nodes, cells, colors=np.clip(colors, 0, 1), material=MATERIAL)


def textured_mesh() -> viewer.Mesh:
    nodes, cells, uv = torus()
    rng = np.random.default_rng(27)
    tex = rng.integers(40, 255, size=(4, 8, 3), dtype=np.uint8)  # 4 x 8 texels of colour
    return viewer.Mesh(nodes, cells, uv=uv * [2.0, 1.0], texture=tex, material=MATERIAL)


@pytest.fixture(scope="module")
def page():
    if CHROMIUM is None:
        pytest.skip("no chromium on PATH (apt-get install chromium)")
    pytest.importorskip("playwright", reason="the test extra: pip install 'viewer[test]'")
    from playwright.sync_api import sync_playwright

    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=["--no-sandbox"])
        try:
            pg = browser.new_page(viewport={"width": 600, "height": 500}, device_scale_factor=1)
            errors: list[str] = []
            pg.on("pageerror", lambda e: errors.append(str(e)))
            pg.errors = errors  # type: ignore[attr-defined]
            yield pg
        finally:
            browser.close()


def open_page(page, path: Path) -> None:
    page.errors.clear()
    page.goto(path.as_uri())
    wait_still(page)


def wait_still(page) -> None:
    page.wait_for_function(
        "['still', 'failed'].includes(document.documentElement.dataset.viewer)", timeout=30000
    )
    assert page.errors == []
    assert page.evaluate("document.documentElement.dataset.viewer") == "still"


def canvas_pixels(page) -> np.ndarray:
    from PIL import Image

    url = page.evaluate("document.querySelector('canvas').toDataURL('image/png')")
    img = Image.open(io.BytesIO(base64.b64decode(url.split(",", 1)[1])))
    return np.asarray(img.convert("RGB"))


def assert_same(expected: np.ndarray, actual: np.ndarray) -> None:
    assert actual.shape == expected.shape
    result = viewer.compare(expected, actual)
    assert result.passed, str(result)


@pytest.mark.gpu
@pytest.mark.parametrize("samples", [0, 4])
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_page_is_the_shot_with_node_colours(page, tmp_path, shading, samples):
    mesh = colored_mesh()
    kw = dict(shading=shading, size=SIZE, samples=samples, lights=LIGHTS, view="iso")
    out = viewer.export(mesh, tmp_path / "view.html", **kw)
    open_page(page, out)
    web = canvas_pixels(page)
    shot = viewer.render(mesh, **kw)
    assert web.std() > 10  # something lit was drawn, not a cleared canvas
    assert_same(shot, web)


@pytest.mark.gpu
def test_the_pages_msaa_changes_the_pixels_the_shots_does(page, tmp_path):
    """MSAA on is not a no-op in the page: 4 samples change the pixels (cell and silhouette
    edges) that they change in viewer shot, and about as many."""
    mesh = colored_mesh()
    kw = dict(shading="flat", size=SIZE, lights=LIGHTS)
    web, shot = [], []
    for samples in (0, 4):
        open_page(page, viewer.export(mesh, tmp_path / f"s{samples}.html", samples=samples, **kw))
        web.append(canvas_pixels(page).astype(int))
        shot.append(viewer.render(mesh, samples=samples, **kw).astype(int))
    in_web = np.abs(web[1] - web[0]).max(axis=2) > 10
    in_shot = np.abs(shot[1] - shot[0]).max(axis=2) > 10
    assert in_shot.sum() > 200
    assert (in_web & in_shot).sum() > 0.7 * (in_web | in_shot).sum()


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_page_is_the_shot_with_a_texture(page, tmp_path, shading):
    mesh = textured_mesh()
    kw = dict(shading=shading, size=SIZE, samples=4, lights=LIGHTS[:1], view="top")
    out = viewer.export(mesh, tmp_path / "view.html", **kw)
    open_page(page, out)
    shot = viewer.render(mesh, **kw)
    assert_same(shot, canvas_pixels(page))


@pytest.mark.gpu
@pytest.mark.parametrize("alpha_mode", ["OPAQUE", "MASK"])
def test_page_is_the_shot_of_a_gltf_srgb_texture(page, tmp_path, alpha_mode):
    """glTF: an sRGB base-colour texture (decoded before filtering), sRGB output, an alpha
    mask (MASK: the texels under the cutoff not drawn)."""
    from test_textures import checker, write_glb

    alpha = np.where(np.indices((8, 16)).sum(axis=0) % 3 == 0, 0, 255)
    glb = write_glb(tmp_path / "grid.glb", checker(alpha=alpha), alpha_mode)
    kw = dict(shading="phong", size=SIZE, samples=0, lights=LIGHTS[:1], view="iso")
    for shading in ("flat", "gouraud", "phong"):
        kw["shading"] = shading
        open_page(page, viewer.export(str(glb), tmp_path / "view.html", **kw))
        assert_same(viewer.render(str(glb), **kw), canvas_pixels(page))


@pytest.mark.gpu
def test_page_is_the_shot_of_two_parts_with_their_own_textures_and_two_meshes(page, tmp_path):
    """An OBJ of two usemtl groups, each its own map_Kd (parts: each item draws its range
    with its texture), beside a second mesh with node colours: one page, both meshes."""
    from PIL import Image
    from test_textures import checker, write_obj

    path = write_obj(tmp_path, checker(seed=1))
    Image.fromarray(checker(8, 4, seed=2), "RGBA").save(tmp_path / "other.png")
    mtl = (tmp_path / "grid.mtl").read_text()
    (tmp_path / "grid.mtl").write_text(mtl + mtl.replace("checker", "other"))
    lines = path.read_text().splitlines()
    faces = [ln for ln in lines if ln.startswith("f ")]
    rest = [ln for ln in lines if not ln.startswith(("f ", "usemtl"))]
    half = len(faces) // 2
    groups = ["usemtl checker", *faces[:half], "usemtl other", *faces[half:]]
    path.write_text("\n".join(rest + groups) + "\n")
    nodes, cells, _ = torus()
    write_ply(tmp_path / "torus.ply", nodes * 0.5 + [0.5, 0.5, 0.5], cells, single=True)
    scene = tmp_path / "two.toml"
    scene.write_text(
        '[[mesh]]\npath = "grid.obj"\n\n[[mesh]]\npath = "torus.ply"\n\n'
        '[mesh.material]\ndiffuse_color = "#3080ff"\n'
    )
    kw = dict(size=SIZE, samples=4, lights=LIGHTS, view="iso")
    for shading in ("flat", "phong"):
        open_page(page, viewer.export(str(scene), tmp_path / "view.html", shading=shading, **kw))
        assert_same(viewer.render(str(scene), shading=shading, **kw), canvas_pixels(page))


def field_mesh() -> viewer.Mesh:
    """The torus with a node field "s" (smooth) and a cell field "c" (positive, one NaN)."""
    nodes, cells, _ = torus()
    s = nodes[:, 2] + 0.3 * np.cos(3 * np.arctan2(nodes[:, 1], nodes[:, 0]))
    c = 1.0 + np.arange(len(cells)) % 17 * 0.5
    c[5] = np.nan
    return viewer.Mesh(nodes, cells, fields={"s": s, "c": c}, material=MATERIAL)


@pytest.mark.gpu
@pytest.mark.parametrize("shading", ["flat", "gouraud", "phong"])
def test_page_is_the_shot_of_a_scalar_field(page, tmp_path, shading):
    """field.glsl in the page: a node field through a continuous map and range, and a cell
    field (flat: the cell's own value) in log-scaled bands with a NaN colour."""
    mesh = field_mesh()
    kw = dict(shading=shading, size=SIZE, samples=0, lights=LIGHTS, view="iso")
    for field in (
        dict(scalars="s", cmap="plasma", clim=(-0.4, 0.5)),
        dict(scalars="c", bands=5, log=True, nan_color=(1.0, 0.0, 1.0)),
    ):
        open_page(page, viewer.export(mesh, tmp_path / "view.html", **kw, **field))
        web = canvas_pixels(page)
        assert_same(viewer.render(mesh, **kw, **field), web)
        assert not viewer.compare(viewer.render(mesh, **kw), web).passed  # the map was drawn


def glass_scene(tmp_path: Path) -> Path:
    """A torus of opacity 0.45 in front of an opaque one, lit by LIGHTS."""
    nodes, cells, _ = torus()
    write_ply(tmp_path / "torus.ply", nodes, cells, single=True)
    lights = "".join(
        f'[[light]]\ntype = "{li.type}"\n'
        f"{'direction' if li.type == 'directional' else 'position'} = {list(li.vector)}\n"
        f"intensity = {list(li.intensity)}\n\n"
        for li in LIGHTS
    )
    scene = tmp_path / "glass.toml"
    scene.write_text(
        f'{lights}[[mesh]]\npath = "torus.ply"\n[mesh.material]\ndiffuse_color = "#e08030"\n\n'
        '[[mesh]]\npath = "torus.ply"\nopacity = 0.45\n[mesh.material]\n'
        'diffuse_color = "#3080ff"\nks = 0.6\n[mesh.transform]\ntranslate = [0.3, 0.2, 0.6]\n'
    )
    return scene


@pytest.mark.gpu
@pytest.mark.parametrize(
    "shading, samples", [("flat", 0), ("gouraud", 0), ("phong", 0), ("phong", 4)]
)
def test_page_is_the_shot_of_a_transparent_scene(page, tmp_path, shading, samples):
    """Depth peeling in the page with peeling.py's programs: a torus of opacity 0.45 over an
    opaque one, as viewer shot draws it, and unlike the scene drawn opaque."""
    scene = glass_scene(tmp_path)
    kw = dict(shading=shading, size=SIZE, samples=samples, view="iso")
    open_page(page, viewer.export(str(scene), tmp_path / "view.html", **kw))
    web = canvas_pixels(page)
    assert_same(viewer.render(str(scene), **kw), web)
    opaque = viewer.render(str(scene), opacity=1.0, **kw)
    assert (np.abs(opaque.astype(int) - web).max(axis=2) > 30).sum() > 300  # seen through


def test_the_canvas_is_first_and_at_the_scene_size(page, tmp_path):
    out = viewer.export(colored_mesh(), tmp_path / "view.html", size=SIZE, lights=LIGHTS)
    text = out.read_text()
    assert "http://" not in text and "https://" not in text  # nothing fetched
    open_page(page, out)
    box = page.evaluate(
        "(() => { const c = document.querySelector('canvas'); const r = "
        "c.getBoundingClientRect(); return [c.width, c.height, r.width, r.height, "
        "document.body.firstElementChild === c]; })()"
    )
    assert box == [SIZE[0], SIZE[1], SIZE[0], SIZE[1], True]


def camera_snippet(page) -> str:
    return page.evaluate("document.getElementById('camera').textContent")


@pytest.mark.gpu
def test_a_drag_orbits_and_its_still_is_the_shot_of_its_camera(page, tmp_path):
    mesh = colored_mesh()
    kw = dict(shading="phong", size=SIZE, samples=0, lights=LIGHTS)
    out = viewer.export(mesh, tmp_path / "view.html", **kw)
    open_page(page, out)
    before = canvas_pixels(page)
    snippet0 = camera_snippet(page)
    page.mouse.click(80, 60)  # a click without a drag changes nothing
    page.wait_for_timeout(300)
    assert camera_snippet(page) == snippet0
    assert np.array_equal(canvas_pixels(page), before)
    page.mouse.move(80, 60)
    page.mouse.down()
    page.mouse.move(110, 50, steps=4)
    page.mouse.up()
    wait_still(page)
    snippet = camera_snippet(page)
    assert snippet != snippet0
    after = canvas_pixels(page)
    assert np.abs(after.astype(int) - before).max() > 50  # the picture moved
    assert_same(shot_of_the_printed_camera(page, mesh, kw), after)  # the printed camera's


@pytest.mark.gpu
def test_the_g_key_gives_the_gouraud_shot(page, tmp_path):
    mesh = colored_mesh()
    kw = dict(shading="phong", size=SIZE, samples=4, lights=LIGHTS)
    out = viewer.export(mesh, tmp_path / "view.html", **kw)
    open_page(page, out)
    page.keyboard.press("g")
    wait_still(page)
    assert_same(viewer.render(mesh, **{**kw, "shading": "gouraud"}), canvas_pixels(page))
    page.keyboard.press("Tab")  # the cycle: Gouraud -> Phong
    wait_still(page)
    assert 'shading = "phong"' in camera_snippet(page)
    assert_same(viewer.render(mesh, **kw), canvas_pixels(page))


def shot_of_the_printed_camera(page, mesh, kw) -> np.ndarray:
    """viewer.render of the scene with the page's printed camera (tomllib reads it)."""
    cam = tomllib.loads(camera_snippet(page))["camera"]
    drawn = viewer.render(mesh, return_scene=True, **kw)[1]
    given = {k: tuple(v) if isinstance(v, list) else v for k, v in cam.items()}
    return viewer.render(
        dataclasses.replace(drawn, camera=dataclasses.replace(drawn.camera, **given))
    )


@pytest.mark.gpu
def test_w_gives_the_wireframe_shot_and_o_the_orthographic_one(page, tmp_path):
    mesh = colored_mesh()
    kw = dict(shading="gouraud", size=SIZE, samples=0, lights=LIGHTS)
    out = viewer.export(mesh, tmp_path / "view.html", **kw)
    open_page(page, out)
    plain = canvas_pixels(page)
    page.keyboard.press("w")
    wait_still(page)
    wired = canvas_pixels(page)
    assert (np.abs(wired.astype(int) - plain).max(axis=2) > 50).sum() > 200  # lines drawn
    assert_same(viewer.render(mesh, wireframe=True, **kw), wired)
    page.keyboard.press("w")
    page.keyboard.press("o")
    wait_still(page)
    assert 'projection = "orthographic"' in camera_snippet(page)
    assert_same(shot_of_the_printed_camera(page, mesh, kw), canvas_pixels(page))


@pytest.mark.gpu
def test_b_culls_and_right_or_shift_drags_pan_as_the_shots(page, tmp_path):
    """B: back-face culling (an open tube shows its inside); right drag and Shift+left drag
    pan: the target and eye move together, and each still is the printed camera's shot."""
    nodes, cells, _ = torus()
    mesh = viewer.Mesh(nodes, cells[nodes[cells[:, 0], 2] <= 0], material=MATERIAL)
    kw = dict(shading="gouraud", size=SIZE, samples=0, lights=LIGHTS, view="iso")
    open_page(page, viewer.export(mesh, tmp_path / "view.html", **kw))
    plain = canvas_pixels(page)
    page.keyboard.press("b")
    wait_still(page)
    culled = canvas_pixels(page)
    assert "cull_back = true" in camera_snippet(page)
    assert (np.abs(culled.astype(int) - plain).max(axis=2) > 30).sum() > 100  # inside gone
    assert_same(viewer.render(mesh, cull_back=True, **kw), culled)
    for button, shift in (("right", False), ("left", True)):
        before = tomllib.loads(camera_snippet(page))["camera"]
        if shift:
            page.keyboard.down("Shift")
        page.mouse.move(80, 60)
        page.mouse.down(button=button)
        page.mouse.move(100, 70, steps=3)
        page.mouse.up(button=button)
        if shift:
            page.keyboard.up("Shift")
        wait_still(page)
        after = tomllib.loads(camera_snippet(page))["camera"]
        # controller.py's pan of (20, 10) pixels: the point at the target's depth follows
        eye, target, up = (np.array(before[k]) for k in ("eye", "target", "up"))
        f = (target - eye) / np.linalg.norm(target - eye)
        u = up - f * (up @ f)
        u /= np.linalg.norm(u)
        per_px = 2 * np.linalg.norm(target - eye) * np.tan(np.radians(before["fov"]) / 2) / 120
        expected = (-20 * np.cross(f, u) + 10 * u) * per_px
        moved = np.subtract(after["target"], before["target"])
        assert np.allclose(moved, expected, rtol=1e-6, atol=1e-9), (moved, expected)
        offset = np.subtract(after["eye"], after["target"])
        assert np.allclose(offset, eye - target, atol=1e-9)  # panned, not orbited
        shot = shot_of_the_printed_camera(page, mesh, {**kw, "cull_back": True})
        assert_same(shot, canvas_pixels(page))


@pytest.mark.gpu
def test_l_cycles_the_lights_as_the_shots_of_each_alone(page, tmp_path):
    """L: all lights, then each alone (the snippet prints it as the scene's [[light]]), then
    all again. Shift+L: the headlight along the view direction, after them, following an
    orbit; the snippet's lights and camera are the shot's."""
    mesh = colored_mesh()
    kw = dict(shading="phong", size=SIZE, samples=0, view="iso")
    open_page(page, viewer.export(mesh, tmp_path / "view.html", lights=LIGHTS, **kw))
    every = canvas_pixels(page)
    for light in LIGHTS:
        page.keyboard.press("l")
        wait_still(page)
        printed = tomllib.loads(camera_snippet(page))["light"]
        where = "direction" if light.type == "directional" else "position"
        assert printed == [
            {"type": light.type, where: list(light.vector), "intensity": list(light.intensity)}
        ]
        alone = canvas_pixels(page)
        assert_same(viewer.render(mesh, lights=[light], **kw), alone)
        assert not viewer.compare(every, alone).passed
    page.keyboard.press("l")
    wait_still(page)
    assert "[[light]]" not in camera_snippet(page)
    assert np.array_equal(canvas_pixels(page), every)
    for orbit in (False, True):
        if orbit:
            page.mouse.move(80, 60)
            page.mouse.down()
            page.mouse.move(110, 45, steps=3)
            page.mouse.up()
        else:
            page.keyboard.press("Shift+L")
        wait_still(page)
        printed = tomllib.loads(camera_snippet(page))
        cam, lights = printed["camera"], printed["light"]
        forward = np.subtract(cam["target"], cam["eye"])
        assert len(lights) == len(LIGHTS) + 1 and lights[-1]["type"] == "directional"
        assert np.allclose(lights[-1]["direction"], forward / np.linalg.norm(forward), atol=1e-12)
        assert lights[-1]["intensity"] == [1.0, 1.0, 1.0]
        given = [
            Light(
                li["type"], tuple(li.get("direction", li.get("position"))), tuple(li["intensity"])
            )
            for li in lights
        ]
        headlit = canvas_pixels(page)
        shot = shot_of_the_printed_camera(page, mesh, {**kw, "lights": given})
        assert_same(shot, headlit)
        assert not viewer.compare(every, headlit).passed  # the headlight adds light
    page.keyboard.press("Shift+L")
    wait_still(page)
    assert "[[light]]" not in camera_snippet(page)


def png_pixels(data: bytes) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(io.BytesIO(data)).convert("RGB"))


@pytest.mark.gpu
def test_the_static_widget_is_the_page_with_the_shot_as_its_fallback(page, tmp_path):
    mesh = colored_mesh()
    kw = dict(shading="gouraud", size=SIZE, samples=0, lights=LIGHTS)
    bundle = viewer.widget(mesh, static=True, **kw)._repr_mimebundle_()
    shot = viewer.render(mesh, **kw)
    assert np.array_equal(png_pixels(base64.b64decode(bundle["image/png"])), shot)
    doc = tmp_path / "output.html"  # the notebook's output cell, as nbviewer shows it
    doc.write_text(f"<!doctype html><html><body>{bundle['text/html']}</body></html>")
    # Scripts run: the page, in its iframe, draws the shot.
    page.goto(doc.as_uri())
    page.wait_for_selector("iframe")
    frame = page.frames[1]
    frame.wait_for_function("document.documentElement.dataset.viewer === 'still'")
    url = frame.evaluate("document.querySelector('canvas').toDataURL('image/png')")
    assert_same(shot, png_pixels(base64.b64decode(url.split(",", 1)[1])))
    # Scripts stripped or off: the <img> is the shot.
    context = page.context.browser.new_context(java_script_enabled=False)
    try:
        bare = context.new_page()
        bare.goto(doc.as_uri())
        assert bare.locator("iframe").count() == 0
        assert np.array_equal(png_pixels(bare.locator("img").screenshot()), shot)
    finally:
        context.close()


def test_the_bindings_in_the_page_are_the_tables(tmp_path):
    from viewer.surfaces.bindings import BINDINGS
    from viewer.surfaces.webpage import PAGE_COMMANDS

    out = viewer.export(colored_mesh(), tmp_path / "view.html", size=SIZE)
    meta = re.search(r"id='viewer-meta'>(.*?)</script>", out.read_text(), re.S)
    assert meta is not None
    rows = json.loads(meta.group(1))["bindings"]
    assert rows == [
        {"key": b.key, "mods": b.mods, "command": b.command, "doc": b.doc}
        for b in BINDINGS
        if b.command in PAGE_COMMANDS
    ]
    assert {r["key"] for r in rows} >= {"F", "G", "P", "1", "2", "3", "4", "O", "R"}


def test_what_the_page_cannot_draw_is_refused_and_nothing_written(tmp_path):
    cloud = tmp_path / "cloud.ply"
    cloud.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n1 0 0\n0 1 0\n"
    )
    tri = tmp_path / "tri.ply"
    tri.write_text(
        cloud.read_text().replace(
            "end_header", "element face 1\nproperty list uchar int vertex_indices\nend_header"
        )
        + "3 0 1 2\n"
    )
    normals = tmp_path / "normals.toml"
    normals.write_text('[[mesh]]\npath = "tri.ply"\n\n[render]\nnode_normals = true\n')
    clouds = tmp_path / "clouds.toml"
    clouds.write_text('[[mesh]]\npath = "tri.ply"\n\n[[mesh]]\npath = "cloud.ply"\n')
    out = tmp_path / "view.html"
    later = "not drawn by the browser page yet"
    for args, says in (  # each line names the input and the flag or key
        ([str(cloud)], f"{cloud}: a point cloud; the page draws cells only"),
        (
            [str(tri), "--background", "none"],
            f"error: {tri}: --background (a transparent background): {later}",
        ),
        ([str(normals)], f"{normals}: render.node_normals (the node-normal overlay): {later}"),
        ([str(clouds)], f"{clouds}: {cloud}: a point cloud; the page draws cells only"),
    ):
        r = subprocess.run(
            [sys.executable, "-m", "viewer", "export", *args, "-o", str(out)],
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert r.returncode == 2, r.stderr
        assert len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
        assert says in r.stderr
        assert not out.exists()
        assert sorted(tmp_path.iterdir()) == sorted([cloud, tri, normals, clouds])  # no temp


def viewer_cli(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "viewer", *args], capture_output=True, text=True, timeout=300
    )


@pytest.mark.gpu
def test_the_compare_reports_live_views_keep_their_cameras_together(page, tmp_path):
    from viewer.surfaces.offscreen import write_png

    nodes, cells, _ = torus()
    for side, shading in (("A", "phong"), ("B", "flat")):
        (tmp_path / side).mkdir()
        write_ply(tmp_path / side / "torus.ply", nodes, cells, single=True)
        png = tmp_path / side / "t.png"
        r = viewer_cli(
            "shot",
            str(tmp_path / side / "torus.ply"),
            "-o",
            str(png),
            "--shading",
            shading,
            "--size",
            "160x120",
            "--samples",
            "0",
        )
        assert r.returncode == 0, r.stderr
    # A PNG whose scene names a mesh outside its folder: no live view, nothing read there.
    outside = tmp_path / "secret.ply"
    write_ply(outside, nodes, cells, single=True)
    for side, level in (("A", 0), ("B", 200)):
        scene = '[[mesh]]\npath = "../secret.ply"\n'
        write_png(
            tmp_path / side / "evil.png",
            np.full((120, 160, 3), level, np.uint8),
            {"viewer:scene": scene},
        )
    report = tmp_path / "R.html"
    r = viewer_cli(
        "compare", str(tmp_path / "A"), str(tmp_path / "B"), "--html", str(report), "--live"
    )
    assert r.returncode == 1, r.stderr
    text = report.read_text()
    assert text.count('<iframe class="live') == 2  # the one differing pair with its scenes
    assert "no live views: expected: " in text and "secret.ply" in text
    assert "outside the mesh file&#x27;s folder" in text
    page.errors.clear()
    page.set_viewport_size({"width": 1200, "height": 1600})
    page.goto(report.as_uri())
    handles = [page.locator(f"iframe.live.{side}") for side in ("expected", "actual")]
    views = [h.element_handle().content_frame() for h in handles]
    for v in views:
        v.wait_for_function("document.documentElement.dataset.viewer === 'still'")
    snippet = "document.getElementById('camera').textContent"
    before = [v.evaluate(snippet) for v in views]
    box = handles[0].bounding_box()
    x, y = box["x"] + 80, box["y"] + 60
    page.mouse.move(x, y)
    page.mouse.down()
    page.mouse.move(x + 30, y - 10, steps=4)
    page.mouse.up()
    views[0].wait_for_function("document.documentElement.dataset.viewer === 'still'")
    moved = views[0].evaluate(snippet)
    assert moved != before[0]
    camera = lambda t: tomllib.loads(t)["camera"]  # noqa: E731
    for _ in range(100):  # the other view is set through the report's script
        if camera(views[1].evaluate(snippet)) == camera(moved):
            break
        page.wait_for_timeout(200)
    assert camera(views[1].evaluate(snippet)) == camera(moved)
    assert 'shading = "flat"' in views[1].evaluate(snippet)  # each keeps its own method


def test_a_pngs_scene_never_opens_a_mesh_outside_its_folders(tmp_path):
    """Hostile scenes in PNGs (the pattern of tests/test_hostile_files.py: a child process
    whose every open is logged): mesh paths out of the folders, absolute, URLs, a FIFO, deep
    nesting; each pair says why it has no live views, and the secret is never opened."""
    from viewer.surfaces.offscreen import write_png

    nodes, cells, _ = torus(6, 4)
    secret = tmp_path / "secret.ply"
    write_ply(secret, nodes, cells, single=True)
    (tmp_path / "A").mkdir()
    (tmp_path / "B").mkdir()
    os.mkfifo(tmp_path / "A" / "fifo.ply")
    (tmp_path / "secret.mtl").write_text("newmtl m\nKd 0 1 0\n")
    obj = "mtllib ../secret.mtl\nv 0 0 0\nv 1 0 0\nv 0 1 0\nusemtl m\nf 1 2 3\n"
    for side in ("A", "B"):
        (tmp_path / side / "m.obj").write_text(obj)
    os.symlink(secret, tmp_path / "A" / "link.ply")
    scenes = {
        "up.png": '[[mesh]]\npath = "../secret.ply"\n',
        "abs.png": f"[[mesh]]\npath = {json.dumps(str(secret))}\n",
        "url.png": '[[mesh]]\npath = "https://example.com/secret.ply"\n',
        "fifo.png": '[[mesh]]\npath = "fifo.ply"\n',
        "link.png": '[[mesh]]\npath = "link.ply"\n',
        "deep.png": "x = " + "[" * 200 + "]" * 200 + "\n",
        "grant.png": '[[mesh]]\npath = "m.obj"\nside_files = ".."\n',  # a folder granted
    }
    for name, scene in scenes.items():
        for side, level in (("A", 0), ("B", 200)):
            img = np.full((12, 16, 3), level, np.uint8)
            write_png(tmp_path / side / name, img, {"viewer:scene": scene})
    log = tmp_path / "opened.txt"
    report = tmp_path / "R.html"
    r = subprocess.run(
        [sys.executable, "-c", WATCH, "compare", "A", "B", "--html", str(report), "--live"],
        cwd=tmp_path,
        env={**os.environ, "OPENED_LOG": str(log)},
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert r.returncode == 1, r.stderr
    assert "Traceback" not in r.stderr
    text = report.read_text()
    opened = {os.path.realpath(p) for p in log.read_text().splitlines() if p}
    assert str(secret.resolve()) not in opened
    assert str((tmp_path / "A" / "fifo.ply").resolve()) not in opened
    assert str((tmp_path / "secret.mtl").resolve()) not in opened
    why = {
        "up.png": "its mesh ../secret.ply: outside the mesh file&#x27;s folder",
        "abs.png": f"its mesh {secret}: an absolute path",
        "url.png": "its mesh https://example.com/secret.ply: a URL",
        "fifo.png": "its mesh fifo.ply: not a regular file",
        "link.png": "its mesh link.ply: outside the mesh file&#x27;s folder",
        "deep.png": "its scene: invalid TOML: nested 200 deep (at most 64)",
        "grant.png": "its mesh m.obj: side_files ..: outside the compared folder",
    }
    for name, says in why.items():  # each pair's one line names its PNG and why
        assert f"no live views: expected: A/{name}: {says}<" in text, name
    assert text.count("no live views: expected: ") == len(scenes)
    assert "<iframe" not in text


def test_a_scene_key_the_page_does_not_know_is_refused_by_name():
    """A key added to the scene for a later feature is refused while it is set, never drawn
    without it; the line names the input (scene file, else the mesh) and the key."""
    from viewer.errors import SceneError
    from viewer.scene import spec
    from viewer.surfaces.webpage import _unknown_keys

    @dataclasses.dataclass(frozen=True)
    class Render(spec.Render):
        glow: bool = False

    mesh = spec.Scene(meshes=(spec.MeshSpec(Path("a.ply")),))
    _unknown_keys(Render(), mesh)  # at its default: drawn
    _unknown_keys(spec.Render(wireframe=True, samples=0), mesh)  # known keys
    with pytest.raises(SceneError, match=r"^a.ply: render.glow: not drawn by the browser"):
        _unknown_keys(Render(glow=True), mesh)
    scene = dataclasses.replace(mesh, source=Path("s.toml"))
    with pytest.raises(SceneError, match=r"^s.toml: render.glow: not drawn by the browser"):
        _unknown_keys(Render(glow=True), scene)


def test_a_refusal_names_the_scene_file_and_which_mesh(tmp_path):
    """From a scene file: the file and the key as the file spells it (mesh[i]. of several)."""
    from viewer.errors import SceneError
    from viewer.scene import spec
    from viewer.surfaces.webpage import _unknown_keys

    nodes, cells, _ = torus(6, 4)
    write_ply(tmp_path / "t.ply", nodes, cells, single=True)
    scene = tmp_path / "two.toml"
    scene.write_text(
        '[[mesh]]\npath = "t.ply"\n\n[[mesh]]\npath = "t.ply"\n\n[render]\ntitle = "hi"\n'
    )
    out = tmp_path / "view.html"
    with pytest.raises(SceneError) as e:
        viewer.export(str(scene), out)
    assert str(e.value) == f"{scene}: render.title (a title): not drawn by the browser page yet"
    assert not out.exists()

    @dataclasses.dataclass(frozen=True)
    class MeshSpec(spec.MeshSpec):
        glow: float = 0.0  # a mesh key of a later feature

    two = spec.Scene(meshes=(MeshSpec(Path("a.ply")), MeshSpec(Path("b.ply"), glow=1.0)))
    two = dataclasses.replace(two, source=scene)
    with pytest.raises(SceneError) as e:
        _unknown_keys(two.meshes[1], two, two.meshes[1])
    assert str(e.value) == f"{scene}: mesh[1].glow: not drawn by the browser page yet"
    one = spec.Scene(meshes=(two.meshes[1],))  # a mesh input: its path
    with pytest.raises(SceneError, match=r"^b.ply: mesh.glow: not drawn by the browser"):
        _unknown_keys(one.meshes[0], one, one.meshes[0])


STATES = """
window.viewerStates = [];
new MutationObserver((records) => {
  for (const r of records) window.viewerStates.push(r.oldValue);
  window.viewerStates.push(document.documentElement.dataset.viewer);
}).observe(document, {subtree: true, attributeFilter: ["data-viewer"], attributeOldValue: true});
"""


def states(pg) -> list[str]:
    """The dataset.viewer values since the last call, repeats folded (STATES records them)."""
    seen = pg.evaluate("window.viewerStates.splice(0)")
    return [s for i, s in enumerate(seen) if s is not None and (i == 0 or s != seen[i - 1])]


def covering(pg) -> list[list[float]]:
    """Points of the canvas (every 7th pixel) where the topmost element is not the canvas."""
    return pg.evaluate(
        "(() => { const c = document.querySelector('canvas'), out = [];"
        " for (let x = 0.5; x < c.width; x += 7) for (let y = 0.5; y < c.height; y += 7)"
        "   if (document.elementFromPoint(x, y) !== c) out.push([x, y]); return out; })()"
    )


@pytest.mark.gpu
def test_the_keys_wheel_and_reset_give_the_shots_and_nothing_covers_the_canvas(page, tmp_path):
    """The page's contract and the rest of its keys: dataset.viewer is "loading" before the
    first still and "moving" between an input and its still; nothing lies over the canvas;
    the wheel zooms (exp(0.1) per notch, the printed camera's shot); `F` is the flat shot, `1`
    and `3` drop the ambient and specular terms (the shots of ka = 0, ks = 0), `R` resets;
    the help under the canvas is bindings.py's rows."""
    from viewer.surfaces.bindings import BINDINGS
    from viewer.surfaces.webpage import PAGE_COMMANDS

    mesh = colored_mesh()
    kw = dict(shading="phong", size=SIZE, samples=0, lights=LIGHTS, view="iso")
    out = viewer.export(mesh, tmp_path / "view.html", **kw)
    pg = page.context.browser.new_page(
        viewport={"width": 600, "height": 500}, device_scale_factor=1
    )
    try:
        pg.add_init_script(STATES)
        pg.goto(out.as_uri())
        pg.wait_for_function("document.documentElement.dataset.viewer === 'still'")
        assert states(pg)[0] == "loading" and states(pg) == []
        first, snippet0 = canvas_pixels(pg), camera_snippet(pg)
        assert covering(pg) == []
        rows = [b for b in BINDINGS if b.command in PAGE_COMMANDS]
        helped = pg.evaluate("document.getElementById('help').textContent").splitlines()
        assert len(helped) == len(rows)
        for ln, b in zip(helped, rows, strict=True):
            assert ln.startswith(f"{b.mods}+{b.key} ".lstrip("+")) and ln.endswith(b.doc), ln
        pg.mouse.move(80, 60)
        pg.mouse.wheel(0, 100)
        pg.wait_for_function("document.documentElement.dataset.viewer === 'still'")
        assert states(pg)[-2:] == ["moving", "still"]
        cam0, cam = (tomllib.loads(s)["camera"] for s in (snippet0, camera_snippet(pg)))
        far0 = np.subtract(cam0["eye"], cam0["target"])
        far = np.subtract(cam["eye"], cam["target"])
        assert np.allclose(far, far0 * np.exp(0.1), rtol=1e-9)  # one notch out
        zoomed = canvas_pixels(pg)
        assert not viewer.compare(first, zoomed).passed
        assert_same(shot_of_the_printed_camera(pg, mesh, kw), zoomed)
        pg.keyboard.press("r")
        pg.wait_for_function("document.documentElement.dataset.viewer === 'still'")
        assert camera_snippet(pg) == snippet0
        assert np.array_equal(canvas_pixels(pg), first)
        pg.keyboard.press("f")
        pg.wait_for_function("document.documentElement.dataset.viewer === 'still'")
        assert_same(viewer.render(mesh, **{**kw, "shading": "flat"}), canvas_pixels(pg))
        pg.keyboard.press("p")
        for key, material in (
            ("1", dataclasses.replace(MATERIAL, ka=0.0)),
            ("3", dataclasses.replace(MATERIAL, ka=0.0, ks=0.0)),
        ):
            pg.keyboard.press(key)
            pg.wait_for_function("document.documentElement.dataset.viewer === 'still'")
            dropped = dataclasses.replace(mesh, material=material)
            web = canvas_pixels(pg)
            assert_same(viewer.render(dropped, **kw), web)
            assert not viewer.compare(first, web).passed  # the term was lit before
        assert covering(pg) == []  # nor after the keys (no frame rate or help drawn over)
    finally:
        pg.close()


def test_the_pages_programs_are_lines_of_the_shader_files_and_its_script_has_none(tmp_path):
    """One shader source: every line of every program in the page (the methods', the
    wireframe's, the peeling passes') is a line of a file in shaders/ or the ES target's
    #version, #define and precision lines; the model (`illuminate`) is defined only by
    lighting.glsl's lines; the page's own script holds no GLSL and no lighting."""
    root = Path(viewer.__file__).resolve().parent.parent / "shaders"
    shader_lines = {ln for f in root.iterdir() if f.is_file() for ln in f.read_text().splitlines()}
    lighting = set((root / "lighting.glsl").read_text().splitlines())
    out = viewer.export(str(glass_scene(tmp_path)), tmp_path / "view.html", size=SIZE)
    text = out.read_text()

    def blob(name: str) -> str:
        found = re.search(rf"id='{name}'>(.*?)</script>", text, re.S)
        assert found is not None
        return found.group(1)

    meta = json.loads(blob("viewer-meta"))
    programs = json.loads(zlib.decompress(base64.b64decode(blob("viewer-programs"))))
    stages = [p[s] for p in programs for s in ("vertex", "fragment")]
    stages += [meta["lines"][s] for s in ("vertex", "fragment")]
    stages += [meta["peel"][p][s] for p in ("composite", "final") for s in ("vertex", "fragment")]
    assert len(stages) > 20
    lit = 0
    for src in stages:
        own = [
            ln
            for ln in src.splitlines()
            if ln not in shader_lines
            and not ln.startswith(("#version 300 es", "#define "))
            and not ln.startswith("precision highp ")
        ]
        assert own == [], own[:3]
        defining = [ln for ln in src.splitlines() if re.match(r"\s*vec3\s+illuminate\s*\(", ln)]
        assert all(ln in lighting for ln in defining)
        lit += bool(defining)
    assert lit >= len(programs)  # each method's program carries the model
    script = text.rsplit("<script>", 1)[1]
    for word in ("#version", "void main", "illuminate", "gl_FragColor", "pow("):
        assert word not in script


def test_a_pngs_side_files_folder_inside_the_compared_folder_is_kept(tmp_path):
    """The other side of the side_files rule: a folder inside the compared one (here its
    `tex` subfolder, named from a PNG one level down) is resolved and kept."""
    from viewer.checking.liveviews import png_scene
    from viewer.surfaces.offscreen import write_png

    (tmp_path / "A" / "tex").mkdir(parents=True)
    (tmp_path / "A" / "run").mkdir()
    nodes, cells, _ = torus(6, 4)
    write_ply(tmp_path / "A" / "run" / "t.ply", nodes, cells, single=True)
    png = tmp_path / "A" / "run" / "t.png"
    scene = '[[mesh]]\npath = "t.ply"\nside_files = "../tex"\n'
    write_png(png, np.zeros((12, 16, 3), np.uint8), {"viewer:scene": scene})
    got = png_scene(png, tmp_path / "A").meshes[0]
    assert Path(got.side_files) == (tmp_path / "A" / "tex").resolve()
    assert Path(got.path) == (tmp_path / "A" / "run" / "t.ply").resolve()
