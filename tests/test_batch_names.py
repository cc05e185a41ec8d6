"""Batch output names never collide (docs/batch.md "Names"): the suffix is replaced by .png
unless another input's output would take that name; then the whole name gets .png."""

from __future__ import annotations

from pathlib import Path

from viewer.batch import expand, unique_names


def test_a_ply_a_stl_and_a_ply_stl_in_one_folder(tmp_path):
    m = tmp_path / "m"
    (m / "sub").mkdir(parents=True)
    for n in ("a.ply", "a.stl", "a.ply.stl", "b.obj", "sub/a.ply", "sub/c.off"):
        (m / n).write_text("solid x\nendsolid x\n")
    out = tmp_path / "out"
    items = expand([str(m)], out)
    got = {
        Path(it.path).relative_to(m).as_posix(): Path(it.output).relative_to(out).as_posix()
        for it in items
    }
    assert got == {
        "a.ply": "a.ply.png",
        "a.stl": "a.stl.png",
        "a.ply.stl": "a.ply.stl.png",  # its plain name, a.ply.png, is a.ply's
        "b.obj": "b.png",
        "sub/a.ply": "sub/a.png",  # another folder: no one else's name
        "sub/c.off": "sub/c.png",
    }
    assert len({it.output for it in items}) == len(items)


def test_the_rule_reaches_a_fixed_point():
    rels = {k: k for k in ("x.ply", "x.ply.stl", "x.ply.stl.obj", "x.stl", "y.obj")}
    names = unique_names(rels)
    assert names == {
        "x.ply": "x.ply.png",
        "x.ply.stl": "x.ply.stl.png",
        "x.ply.stl.obj": "x.ply.stl.obj.png",
        "x.stl": "x.stl.png",
        "y.obj": "y.png",
    }
    assert unique_names({"a.ply": "a.ply"}) == {"a.ply": "a.png"}
