"""`viewer shot` over many inputs (viewer/batch.py) and the item runner (viewer/jobs/): which
inputs make a batch, outputs mirroring inputs, manifests, --resume, the JSON summary, exit
codes, a failing or crashing item never stopping the others, pixels identical to a single
shot, each worker keeping one Renderer, and the same work through a Dask LocalCluster."""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np
import pytest
from cli_run import SMALL, viewer
from PIL import Image

from viewer import batch, jobs
from viewer.checking.exact import icosphere
from viewer.checking.reference import write_ply
from viewer.errors import ViewerError


def spheres(folder: Path, names: list[str], level: int = 2) -> list[Path]:
    nodes, cells = icosphere(level)
    out = []
    for i, name in enumerate(names):
        p = folder / name
        p.parent.mkdir(parents=True, exist_ok=True)
        write_ply(p, nodes * (1.0 + 0.1 * i), cells, single=True)
        out.append(p)
    return out


def pixels(path: Path) -> np.ndarray:
    with Image.open(path) as im:
        return np.asarray(im)


# --------------------------------------------------------------------------- which mode


def test_what_makes_a_batch(tmp_path):
    mesh = spheres(tmp_path, ["a.ply"])[0]
    scene = tmp_path / "s.toml"
    scene.write_text('[mesh]\npath = "a.ply"\n')
    manifest = tmp_path / "m.toml"
    manifest.write_text('[[shot]]\noutput = "x.png"\nmesh.path = "a.ply"\n')
    assert not batch.is_batch([])
    assert not batch.is_batch([str(mesh)], "out.png")
    assert not batch.is_batch([str(scene)], "out.png")
    assert not batch.is_batch([str(tmp_path / "missing.ply")], "out.png")  # single: its error
    assert batch.is_batch([str(mesh), str(mesh)], "out")
    assert batch.is_batch([str(tmp_path)], "out")
    assert batch.is_batch([str(tmp_path / "*.ply")], "out")
    assert batch.is_batch([str(manifest)], "out")
    assert batch.is_batch([str(mesh)], "out/")  # an output folder makes one input a batch
    assert batch.is_batch([str(mesh)], str(tmp_path))


def test_outputs_mirror_inputs_relative_to_their_common_folder(tmp_path):
    spheres(tmp_path, ["m/a.ply", "m/sub/b.ply", "m/sub/b.stl", "m/sub/deep/c.ply"])
    (tmp_path / "m" / ".hidden.ply").write_text("x")
    (tmp_path / "m" / "notes.txt").write_text("x")
    out = tmp_path / "out"
    items = batch.expand([str(tmp_path / "m")], out)
    got = {os.path.relpath(it.path, tmp_path): os.path.relpath(it.output, out) for it in items}
    assert got == {
        "m/a.ply": "a.png",
        "m/sub/b.ply": "sub/b.ply.png",  # b.ply and b.stl would share b.png: both keep suffixes
        "m/sub/b.stl": "sub/b.stl.png",
        "m/sub/deep/c.ply": "sub/deep/c.png",
    }
    # Two paths: relative to the folder they share; a glob: relative to its fixed part.
    items = batch.expand([str(tmp_path / "m/sub/deep/c.ply"), str(tmp_path / "m/a.ply")], out)
    assert [os.path.relpath(it.output, out) for it in items] == ["sub/deep/c.png", "a.png"]
    items = batch.expand([str(tmp_path / "m" / "**" / "*.ply")], out)
    assert sorted(os.path.relpath(it.output, out) for it in items) == [
        "a.png",
        "sub/b.png",
        "sub/deep/c.png",
    ]
    # The same file named twice is one item.
    assert len(batch.expand([str(tmp_path / "m/a.ply")] * 2, out)) == 1


def test_manifest_tables_are_scenes_with_their_outputs(tmp_path):
    spheres(tmp_path, ["a.ply"])
    m = tmp_path / "m.toml"
    m.write_text(
        '[[shot]]\noutput = "sweep/kd3.png"\nmesh.path = "a.ply"\nmaterial.kd = 0.3\n\n'
        '[[shot]]\noutput = "bad.png"\nmesh.path = "a.ply"\nmaterial.ks = -1\n\n'
        '[[shot]]\noutput = "whole.png"\nscene = "a.ply"\n'
    )
    out = tmp_path / "out"
    items = batch.expand([str(m)], out)
    assert [os.path.relpath(it.output, out) for it in items] == [
        "sweep/kd3.png",
        "bad.png",
        "whole.png",
    ]
    assert items[0].scene.meshes[0].material.kd == 0.3
    assert items[0].scene.meshes[0].path == (tmp_path / "a.ply").resolve()
    assert items[1].scene is None and "shot[1]: material.ks" in items[1].error
    assert items[2].scene.meshes[0].path == tmp_path / "a.ply"
    assert items[0].label == f"{m}#shot[0]"


@pytest.mark.parametrize(
    "text, fragment",
    [
        ('[[shot]]\nmesh.path = "a.ply"\n', "shot[0].output: expected a file name ending in .png"),
        ('[[shot]]\noutput = "/abs.png"\n', "must lie inside -o DIR"),
        ('[[shot]]\noutput = "../up.png"\n', "must lie inside -o DIR"),
        ('[[shot]]\noutput = "a.png"\n[[shot]]\noutput = "a.png"\n', "both"),
        ('title = "x"\n[[shot]]\noutput = "a.png"\n', "title: unknown key"),
        ("shot = 3\n", "expected [[shot]] tables"),
    ],
)
def test_a_bad_manifest_is_a_bad_invocation(tmp_path, text, fragment):
    m = tmp_path / "m.toml"
    m.write_text(text)
    with pytest.raises(ViewerError, match=None) as e:
        batch.expand([str(m)], tmp_path / "out")
    assert fragment in str(e.value)


def test_resume_compares_output_and_input_times(tmp_path):
    src, out = tmp_path / "a.ply", tmp_path / "a.png"
    src.write_text("x")
    assert not batch._newer(str(out), (str(src),))  # no output yet
    out.write_text("y")
    now = time.time()
    os.utime(src, (now - 10, now - 10))
    assert batch._newer(str(out), (str(src),))
    os.utime(src, (now + 10, now + 10))  # the input changed after the output was made
    assert not batch._newer(str(out), (str(src),))
    assert not batch._newer(str(out), (str(tmp_path / "gone.ply"),))


def test_a_scene_files_output_is_stale_when_its_mesh_changes(tmp_path):
    spheres(tmp_path, ["a.ply"])
    scene = tmp_path / "s.toml"
    scene.write_text('[mesh]\npath = "a.ply"\n')
    (it,) = batch.expand([str(scene)], tmp_path / "out")
    assert batch._stamps(it) == (str(scene), str((tmp_path / "a.ply").resolve()))


def test_items_keep_the_order_of_the_inputs(tmp_path):
    spheres(tmp_path, ["z.ply", "a.ply"])
    m = tmp_path / "m.toml"
    m.write_text('[[shot]]\noutput = "m.png"\nmesh.path = "a.ply"\n')
    items = batch.expand([str(tmp_path / "z.ply"), str(m), str(tmp_path / "a.ply")], tmp_path)
    assert [Path(it.output).name for it in items] == ["z.png", "m.png", "a.png"]


def test_chunks_keep_every_worker_busy():
    assert [len(c) for c in jobs.chunks(list(range(5)), 2)] == [1] * 5
    sizes = [len(c) for c in jobs.chunks(list(range(1000)), 2)]
    assert sum(sizes) == 1000 and max(sizes) == jobs.MAX_CHUNK
    assert [x for c in jobs.chunks(list(range(37)), 1) for x in c] == list(range(37))


def test_the_same_item_twice_gets_two_outcomes():
    outs, _ = jobs.run_all("test_batch:square", [4, 4, 5], {})
    assert [o.output for o in outs] == ["16", "16", "25"]


# --------------------------------------------------------------------------- the runner
# Items for the runner's own tests: plain Python, importable by a spawned worker.


def square(item: int, options: dict) -> jobs.Outcome:
    if item == options.get("fail"):
        raise ViewerError(f"item {item}: refused")
    if item == options.get("bug"):
        raise ZeroDivisionError("division by zero")
    if item == options.get("crash") and options.get("parent") != os.getpid():
        os._exit(9)  # a worker process dying (a driver crash, the OOM killer)
    return jobs.Outcome(str(item), str(item * item), extra={"pid": os.getpid()})


@pytest.mark.parametrize("workers", [1, 2])
def test_a_failing_item_never_stops_the_others(workers):
    items = list(range(20))
    options = {"fail": 3, "bug": 7, "parent": os.getpid()}
    outs, engine = jobs.run_all("test_batch:square", items, options, workers=workers)
    assert engine == ("inline" if workers == 1 else "pool")
    assert [o.input for o in outs] == [str(i) for i in items]  # in the items' order
    assert [o.output for o in outs if o.status == "ok"] == [
        str(i * i) for i in items if i not in (3, 7)
    ]
    assert outs[3].status == "error" and outs[3].error == "item 3: refused"
    assert outs[7].status == "error" and outs[7].error.startswith(
        "internal error (ZeroDivisionError: division by zero); this is a bug"
    )
    assert jobs.exit_status(outs) == 1 and jobs.counts(outs)["ok"] == 18
    if workers == 2:
        assert len({o.extra["pid"] for o in outs if o.status == "ok"}) == 2


def test_nothing_to_do_starts_no_worker():
    assert jobs.run_all("test_batch:square", [], {}, workers=2) == ([], "pool")


def test_a_worker_that_dies_costs_only_its_item():
    options = {"crash": 11, "parent": os.getpid()}
    outs, _ = jobs.run_all("test_batch:square", list(range(24)), options, workers=2)
    assert outs[11].status == "error" and outs[11].error == jobs.DIED
    assert [o.status for i, o in enumerate(outs) if i != 11] == ["ok"] * 23


def test_progress_bar_on_stderr_with_rate_and_eta(capsys):
    pytest.importorskip("tqdm", reason="the batch extra: pip install 'viewer[batch]'")
    jobs.run_all("test_batch:square", list(range(5)), {}, progress=True, what="shot",
                 on_outcome=lambda o: jobs.say(f"done {o.input}"))  # fmt: skip
    out, err = capsys.readouterr()
    assert out == ""
    assert "5/5" in err and "shot/s" in err and "<00:00" in err  # count, rate, time left
    assert [line for line in err.splitlines() if line.startswith("done ")] == [
        f"done {i}" for i in range(5)
    ]
    jobs.run_all("test_batch:square", list(range(5)), {}, progress=False)
    assert capsys.readouterr().err == ""


def test_summary_schema():
    outs = [
        jobs.Outcome("a.ply", "out/a.png", seconds=0.5),
        jobs.Outcome("b.ply", "out/b.png", status="error", error="b.ply: no such mesh file"),
        jobs.Outcome("c.ply", "out/c.png", status="skipped"),
    ]
    doc = json.loads(json.dumps(jobs.summary("shot", outs, "pool", 2, 1.25)))
    assert doc["schema"] == "viewer-batch/1" and doc["engine"] == "pool" and doc["workers"] == 2
    assert doc["counts"] == {"ok": 1, "differ": 0, "error": 1, "skipped": 1}
    assert doc["items"][1] == {
        "input": "b.ply",
        "output": "out/b.png",
        "status": "error",
        "seconds": 0.0,
        "error": "b.ply: no such mesh file",
        "warnings": [],
    }
    assert jobs.exit_status(outs[::2]) == 0  # skipped counts as done


# --------------------------------------------------------------------------- the command


@pytest.mark.gpu
def test_folder_batch_writes_mirrored_pngs_identical_to_single_shots(tmp_path):
    spheres(tmp_path, ["m/a.ply", "m/sub/b.ply"])
    (tmp_path / "m" / "sub" / "bad.ply").write_text("not a mesh\n")  # fails alone
    r = viewer("shot", str(tmp_path / "m"), "-o", str(tmp_path / "out"), *SMALL, "--json")
    assert r.returncode == 1, r.stderr
    doc = json.loads(r.stdout)
    by = {Path(i["input"]).name: i for i in doc["items"]}
    assert doc["counts"] == {"ok": 2, "differ": 0, "error": 1, "skipped": 0}
    assert by["bad.ply"]["status"] == "error" and "bad.ply" in by["bad.ply"]["error"]
    assert by["a.ply"]["output"] == str(tmp_path / "out" / "a.png")
    assert all(by[n]["seconds"] > 0 for n in by)
    assert "viewer shot: error: " in r.stderr and "Traceback" not in r.stderr
    assert not (tmp_path / "out" / "sub" / "bad.png").exists()
    for rel in ("a", "sub/b"):
        single = tmp_path / f"single-{rel.replace('/', '-')}.png"
        s = viewer("shot", str(tmp_path / "m" / f"{rel}.ply"), "-o", str(single), *SMALL)
        assert s.returncode == 0, s.stderr
        got = pixels(tmp_path / "out" / f"{rel}.png")
        assert np.array_equal(got, pixels(single))
        assert got[..., :3].max() > 100  # something was drawn
    # Without --json, stdout lists what was written, as a single shot does.
    r = viewer("shot", str(tmp_path / "m" / "a.ply"), "-o", str(tmp_path / "o2") + "/", *SMALL)
    assert r.returncode == 0 and r.stdout.split() == [str(tmp_path / "o2" / "a.png")]


@pytest.mark.gpu
def test_two_workers_each_keep_one_renderer(tmp_path):
    names = [f"s{i:02d}.ply" for i in range(12)]
    spheres(tmp_path, [f"m/{n}" for n in names])
    r = viewer("shot", str(tmp_path / "m"), "-o", str(tmp_path / "out"), *SMALL, "--workers", "2")
    assert r.returncode == 0, r.stderr
    r = viewer(
        "shot", str(tmp_path / "m"), "-o", str(tmp_path / "o2"), *SMALL, "--workers", "2", "--json"
    )
    doc = json.loads(r.stdout)
    assert doc["engine"] == "pool" and doc["counts"]["ok"] == 12
    _one_renderer_per_worker(doc["items"], 2)
    inline = viewer("shot", str(tmp_path / "m"), "-o", str(tmp_path / "o1"), *SMALL)
    assert inline.returncode == 0, inline.stderr
    for n in names:
        png = n.replace(".ply", ".png")
        assert np.array_equal(pixels(tmp_path / "o2" / png), pixels(tmp_path / "o1" / png))


def _one_renderer_per_worker(items: list[dict], workers: int) -> None:
    """Every worker drew all its items with one Renderer: per worker process, the kept
    renderer's count runs 1, 2, ... up to that worker's number of items."""
    drawn: dict[str, list[int]] = {}
    for it in items:
        drawn.setdefault(it["worker"], []).append(it["renderer_items"])
    assert 1 <= len(drawn) <= workers
    for counts in drawn.values():
        assert sorted(counts) == list(range(1, len(counts) + 1))
    assert max(len(c) for c in drawn.values()) > 1


@pytest.mark.gpu
def test_manifest_reference_folder_and_resume(tmp_path):
    spheres(tmp_path, ["a.ply"])
    m = tmp_path / "m.toml"
    m.write_text(
        '[[shot]]\noutput = "kd3.png"\nmesh.path = "a.ply"\nmaterial.kd = 0.3\n\n'
        '[[shot]]\noutput = "kd7.png"\nmesh.path = "a.ply"\nmaterial.kd = 0.7\n'
    )
    out, ref = tmp_path / "out", tmp_path / "ref"
    first = viewer("shot", str(m), "-o", str(out), *SMALL, "--reference", str(ref), "--json")
    assert first.returncode == 1  # no references yet: written, and each item 'differs'
    doc = json.loads(first.stdout)
    assert [i["status"] for i in doc["items"]] == ["differ", "differ"]
    assert "did not exist; wrote this render there" in doc["items"][0]["error"]
    assert (ref / "kd3.png").exists() and (ref / "kd7.png").exists()
    with Image.open(out / "kd3.png") as im:
        assert "kd = 0.3" in im.text["viewer:scene"]
    dark, bright = pixels(out / "kd3.png").astype(float), pixels(out / "kd7.png").astype(float)
    assert dark.sum() < bright.sum()
    again = viewer("shot", str(m), "-o", str(out), *SMALL, "--reference", str(ref))
    assert again.returncode == 0, again.stderr
    # --resume: both outputs are newer than the manifest and the mesh; touch the mesh.
    r = viewer("shot", str(m), "-o", str(out), *SMALL, "--resume", "--json")
    assert r.returncode == 0 and json.loads(r.stdout)["counts"]["skipped"] == 2
    later = time.time() + 5
    os.utime(tmp_path / "a.ply", (later, later))
    r = viewer("shot", str(m), "-o", str(out), *SMALL, "--resume", "--json")
    assert json.loads(r.stdout)["counts"] == {"ok": 2, "differ": 0, "error": 0, "skipped": 0}


@pytest.mark.gpu  # runs `viewer shot` (each refused before a context is made)
@pytest.mark.parametrize(
    "args, fragment",
    [
        (["{d}", "-o", "{t}/x.png"], "with many inputs, -o names a folder"),
        (["{t}/nothing/*.ply", "-o", "{t}/o"], "no file matches it as a pattern"),
        (["{d}", "-o", "{t}/o", "--explain"], "--explain: only with one input"),
        (["{d}/a.ply", "-o", "{t}/a.png", "--json"], "--json: only with many inputs"),
        (["{d}/a.ply", "-o", "{t}/a.png", "--workers", "2"], "--workers: only with many"),
        (["{d}", "-o", "{t}/o", "--reference", "{t}/r.png"], "--reference"),
        (["{t}/empty", "-o", "{t}/o"], "no mesh or scene files in"),
        (["-o", "{t}/o/"], "an output folder needs inputs"),
    ],
)
def test_bad_invocations_exit_2_in_one_line(tmp_path, args, fragment):
    d = tmp_path / "m"
    spheres(d, ["a.ply"])
    (tmp_path / "empty").mkdir()
    r = viewer("shot", *[a.format(d=d, t=tmp_path) for a in args])
    assert r.returncode == 2, r.stderr
    assert len(r.stderr.strip().splitlines()) == 1 and fragment in r.stderr, r.stderr
    assert not (tmp_path / "o").exists() and not (tmp_path / "x.png").exists()


@pytest.mark.gpu
def test_workers_flag_is_checked_by_argparse(tmp_path):
    r = viewer("shot", str(tmp_path), "-o", str(tmp_path / "o"), "--workers", "-1")
    assert r.returncode == 2 and "--workers: must be an integer" in r.stderr


# --------------------------------------------------------------------------- Dask


@pytest.mark.gpu
@pytest.mark.slow
def test_dask_local_cluster_of_two_workers(tmp_path):
    """The same work through a Dask LocalCluster (processes): same PNGs as the pool, each
    Dask worker keeping one Renderer across its tasks."""
    pytest.importorskip("distributed", reason="the dask extra: pip install 'viewer[dask]'")
    from distributed import LocalCluster

    names = [f"s{i:02d}.ply" for i in range(10)]
    spheres(tmp_path, [f"m/{n}" for n in names])
    pool = viewer("shot", str(tmp_path / "m"), "-o", str(tmp_path / "pool"), *SMALL)
    assert pool.returncode == 0, pool.stderr
    with LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        # Relative paths, from a folder that is not the workers' working folder.
        assert Path.cwd() != tmp_path
        r = viewer(
            "shot", "m", "-o", "dask", *SMALL, "--dask", cluster.scheduler_address, "--json",
            cwd=tmp_path,
        )  # fmt: skip
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["engine"] == "dask" and doc["counts"]["ok"] == 10
    assert doc["items"][0]["input"] == "m/s00.ply" and doc["items"][0]["output"] == "dask/s00.png"
    _one_renderer_per_worker(doc["items"], 2)
    assert len({it["worker"] for it in doc["items"]}) == 2  # both workers took a share
    for n in names:
        png = n.replace(".ply", ".png")
        assert np.array_equal(pixels(tmp_path / "dask" / png), pixels(tmp_path / "pool" / png))
    # --dask local starts (and stops) its own cluster of --workers processes.
    r = viewer("shot", str(tmp_path / "m"), "-o", str(tmp_path / "local"), *SMALL, "--dask",
               "local", "--workers", "2", "--json")  # fmt: skip
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["counts"]["ok"] == 10
