"""A user's files are never lost, every mistake is one line, work is bounded.

Table-driven over the command line. Each case runs ``mi-envmap`` in this process
(``cli.main``; its output read at the file descriptors by capfd, so that what C++ code
such as OpenEXR prints counts too) in a folder of a user's files, and checks: the exit
status; that stderr is one line that names the user's path, never a temporary file, with
no traceback; that no file or folder was added (no temporary, no output folder); that
every file the user had keeps its bytes and its modification time. Ctrl-C is sent to
real processes in the middle of their work.

 1. --force and the demo's folder replace only what mi-envmap wrote
 2. multi-file writes are all or nothing; no output folder before the inputs are good
 3. messages name the user's path (folders that refuse writes, failed writes)
 4. one line, exit 2, for bad files, bad scenes and bad values (Mitsuba's errors too)
 5. every size is bounded before any work (resolution, samples, rays, memory)
 6. Ctrl-C: status 130, one line, no report, no temporary
 7. Radiance HDR decoding in bounded memory
 8. output folders never write or remove through a symbolic link; temporaries no user's
    file can match
 9. single-file outputs replace only mi-envmap's own files, and never an input
10. one run per folder at a time; SIGTERM as Ctrl-C (status 143); a sweep's workers end
    with it, however it ends
11. a sweep's cache cannot lie: cells checked on reuse, keys over every file a scene reaches
12. every value checked before the work it sizes (budgets, names given twice, seeds, counts,
    non-finite options, variants, scene files Mitsuba's parser cannot take, full disks)
13. --scheduler given up on within its timeout, whatever answers (loopback servers only)
"""

from __future__ import annotations

import dataclasses
import json
import os
import re
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from mi_envmap import cli, limits, sweep
from mi_envmap.cli import analyze as cli_analyze
from mi_envmap import io as mio
from mi_envmap.io import atomic, images
from mi_envmap.errors import InputError
from mi_envmap.sweep.folder import SweepFolder
from mi_envmap.jobs import pool
from support import ROOT

#: Modification time of every file the user had (2001-09-09), so that a rewrite shows.
OLD_MTIME_NS = 1_000_000_000 * 10**9

SCENE = """<scene version="3.0.0">
    <default name="width" value="8"/>
    <default name="height" value="8"/>
    <default name="res" value="4"/>
    <integrator type="path"/>
    <sensor type="perspective">
        <float name="fov" value="30"/>
        <transform name="to_world"><lookat origin="0, 0, 4" target="0, 0, 0" up="0, 1, 0"/></transform>
        <sampler type="independent"><integer name="sample_count" value="1"/></sampler>
        <film type="hdrfilm"><integer name="width" value="$width"/><integer name="height" value="$height"/></film>
    </sensor>
    ENVIRONMENT
    <shape type="sphere" id="ball">BSDF</shape>
</scene>
"""
ENVIRONMENT = """<emitter type="latlong_envmap"><string name="source" value="builtin:test"/>
        <integer name="resolution" value="$res"/></emitter>"""
MIRROR = '<bsdf type="conductor"><string name="material" value="none"/></bsdf>'


def scene_text(environment=ENVIRONMENT, bsdf=MIRROR) -> str:
    return SCENE.replace("ENVIRONMENT", environment).replace("BSDF", bsdf)


def nested_bsdfs(depth: int, outer: str = "twosided") -> str:
    """A BSDF nested ``depth`` deep: twosided in twosided, or blends of a diffuse BSDF."""
    inner = '<bsdf type="diffuse"/>'
    for _ in range(depth):
        inner = (f'<bsdf type="twosided">{inner}</bsdf>' if outer == "twosided" else
                 f'<bsdf type="blendbsdf"><float name="weight" value="0.5"/>{inner}<bsdf type="diffuse"/></bsdf>')
    return inner


SCENES = {
    "scene.xml": scene_text(),
    "two_env.xml": scene_text(ENVIRONMENT + '\n    <emitter type="constant"/>'),
    "badmat.xml": scene_text(bsdf='<bsdf type="reflectmap"><string name="material" value="unobtainium"/>'
                                  '<string name="parameterization" value="cube"/>'
                                  '<string name="source" value="builtin:test"/>'
                                  '<integer name="resolution" value="4"/></bsdf>'),
    "negscale.xml": scene_text(ENVIRONMENT.replace("</emitter>", '<float name="scale" value="-2"/></emitter>')),
    "nanscale.xml": scene_text(ENVIRONMENT.replace("</emitter>", '<float name="scale" value="nan"/></emitter>')),
    "missing_map.xml": scene_text('<emitter type="latlong_envmap"><string name="filename" value="nothere.exr"/>'
                                  '</emitter>'),
    "empty_name.xml": scene_text('<emitter type="latlong_envmap"><string name="filename" value=""/></emitter>'),
    "nested.xml": scene_text(bsdf=nested_bsdfs(20_000)),
    "deep.xml": scene_text(bsdf=nested_bsdfs(100, "blendbsdf")),
    "includes_nested.xml": scene_text(ENVIRONMENT + '\n    <include filename="nested_part.xml"/>'),
    "nested_part.xml": f'<scene version="3.0.0"><shape type="sphere">{nested_bsdfs(30)}</shape></scene>',
}
#: A comparison as small as it goes (the refused ones never render).
TINY_COMPARE = ["--width", "8", "--height", "8", "--res", "4", "--spp", "1", "--frames", "2",
                "--params", "cube", "--modes", "emitter"]


# ------------------------------------------------------------------ the user's folder
@pytest.fixture
def home(tmp_path, monkeypatch):
    """A working folder of a user's files (the current directory while a case runs)."""
    monkeypatch.chdir(tmp_path)
    (tmp_path / "keep.txt").write_text("my notes\n")
    mio.write_map(tmp_path / "env.exr", "latlong", np.full((1, 4, 8, 3), 0.5, np.float32))
    rng = np.random.default_rng(9)
    mio.write_image(tmp_path / "full.exr", rng.random((16, 32, 3)))
    data = (tmp_path / "full.exr").read_bytes()
    (tmp_path / "cut.exr").write_bytes(data[: len(data) * 3 // 4])  # into the pixel data
    from PIL import Image

    picture = (rng.random((16, 32, 3)) * 255).astype(np.uint8)
    Image.fromarray(picture).save(tmp_path / "full.png")
    Image.fromarray(picture).save(tmp_path / "full.jpg", quality=90)
    for ext in ("png", "jpg"):
        data = (tmp_path / f"full.{ext}").read_bytes()
        (tmp_path / f"cut.{ext}").write_bytes(data[: len(data) // 2])
    Image.new("RGB", (1, 1), (90, 90, 90)).save(tmp_path / "one.png")
    (tmp_path / "scenes").mkdir()
    for name, text in SCENES.items():
        (tmp_path / "scenes" / name).write_text(text)
    (tmp_path / "scenes" / "trunc.xml").write_text(SCENES["scene.xml"][:300])
    (tmp_path / "maps").mkdir()
    (tmp_path / "maps" / "env.exr").write_bytes((tmp_path / "env.exr").read_bytes())
    (tmp_path / "results").mkdir()
    (tmp_path / "results" / "keep.txt").write_text("results I keep\n")
    # an old set of cube faces, one of whose names is taken by a folder
    mio.write_map(tmp_path / "faces" / "env.exr", "cube", np.full((6, 4, 4, 3), 0.25, np.float32), "faces")
    (tmp_path / "faces" / "env_negy.exr").unlink()
    (tmp_path / "faces" / "env_negy.exr").mkdir()
    (tmp_path / "adir.exr").mkdir()
    mio.write_map(tmp_path / "huge.exr", "latlong", np.full((1, 4, 8, 3), 3e38, np.float32))  # finite
    for path in tmp_path.rglob("*"):
        if path.is_file():
            os.utime(path, ns=(OLD_MTIME_NS, OLD_MTIME_NS))
    return tmp_path


def snapshot(folder: Path) -> dict:
    """Every file (bytes, mtime), folder and symbolic link (its target) under ``folder``,
    links not followed."""
    out = {}
    for where, dirs, names in os.walk(folder):
        for name in dirs + names:
            path = Path(where, name)
            rel = path.relative_to(folder).as_posix()
            if path.is_symlink():
                out[rel] = ("link", os.readlink(path))
            else:
                out[rel] = (path.read_bytes(), path.stat().st_mtime_ns) if path.is_file() else "folder"
    return out


def run(capfd, *argv):
    """``mi-envmap ARGV`` in this process: (status, stdout, stderr), read at the fds."""
    status = cli.main([str(a) for a in argv])
    out, err = capfd.readouterr()
    return status, out, err


#: How the names of mi-envmap's temporaries look (atomic._temp_path): never in a message.
TEMPORARY_NAME = re.compile(r"\.mi-envmap-[0-9a-f]{16}\.tmp|" + re.escape(atomic.SCRATCH_PREFIX))


def assert_one_line(status, err, names, pattern, want_status=2):
    """One ``mi-envmap: error:`` line, naming ``names`` (unless None), matching
    ``pattern``, no traceback and no temporary file named."""
    assert status == want_status, err
    lines = err.strip("\n").split("\n")
    assert len(lines) == 1, err
    line = lines[0]
    assert line.startswith("mi-envmap: error: "), line
    assert "Traceback" not in err and not TEMPORARY_NAME.search(line), line
    if names is not None:
        assert str(names) in line, line
    assert re.search(pattern, line), line


def assert_refused(home, capfd, argv, names, pattern):
    """The case fails as one line and leaves the user's folder exactly as it was."""
    before = snapshot(home)
    argv = [a.format(home=home) for a in argv]
    status, out, err = run(capfd, *argv)
    assert_one_line(status, err, names.format(home=home) if names else None, pattern)
    assert snapshot(home) == before, "the user's folder changed"


# --------------------------------------------------- 1. what --force may replace
FORCE = [
    ("compare-force-with-a-foreign-file", ["compare", "scenes/scene.xml", "--out", "results", "--force",
                                           *TINY_COMPARE], "results", r"holds keep\.txt, which mi-envmap did not write"),
    ("compare-without-force", ["compare", "scenes/scene.xml", "--out", "results", *TINY_COMPARE],
     "results", r"not empty; use --force"),
    ("compare-into-the-scene-folder", ["compare", "scenes/scene.xml", "--out", "scenes", "--force",
                                       *TINY_COMPARE], "scenes", r"holds scenes/scene\.xml, an input"),
    ("compare-into-a-parent-of-the-scene", ["compare", "scenes/scene.xml", "--out", "{home}", "--force",
                                            *TINY_COMPARE], "{home}", r"holds scenes/scene\.xml, an input"),
    ("compare-into-a-file", ["compare", "scenes/scene.xml", "--out", "keep.txt", *TINY_COMPARE],
     "keep.txt", r"not a folder"),
    ("compare-source-inside-the-output", ["compare", "scenes/scene.xml", "--out", "maps", "--force",
                                          "--source", "maps/env.exr", *TINY_COMPARE], "maps/env.exr", r"an input"),
    ("compare-texturing-force-with-a-foreign-file", ["compare-texturing", "scenes/scene.xml", "--out", "results",
                                                     "--force"], "results", r"holds keep\.txt"),
    ("analyze-without-force", ["analyze", "--res", "4", "--params", "cube", "--out", "results"], "results",
     r"not empty; use --force"),
    ("analyze-force-with-a-foreign-file", ["analyze", "--res", "4", "--params", "cube", "--out", "results",
                                           "--force"], "results", r"holds keep\.txt, which mi-envmap did not write"),
    ("polycube-force-with-a-foreign-file", ["polycube", str(ROOT / "scenes" / "meshes" / "shape_torus.ply"),
                                            "--out", "results", "--force"],
     "results", r"holds keep\.txt"),
    ("demo-into-a-non-empty-folder", ["demo", "--out", "results"], "results",
     r"holds keep\.txt, which mi-envmap did not write"),
    ("demo-force-with-a-foreign-file", ["demo", "--out", "results", "--force"], "results",
     r"holds keep\.txt, which mi-envmap did not write"),
]


@pytest.mark.parametrize("argv, names, pattern", [c[1:] for c in FORCE], ids=[c[0] for c in FORCE])
def test_1_force_never_touches_what_mi_envmap_did_not_write(home, capfd, argv, names, pattern):
    assert_refused(home, capfd, argv, names, pattern)


def test_1b_force_replaces_an_earlier_runs_files_and_nothing_else(home, capfd):
    argv = ["compare", "scenes/scene.xml", "--out", "run", *TINY_COMPARE]
    status, _, err = run(capfd, *argv)
    assert status == 0, err
    listed = json.loads((home / "run" / mio.RUN_MANIFEST).read_text())["files"]
    on_disk = sorted(p.relative_to(home / "run").as_posix() for p in (home / "run").rglob("*")
                     if p.is_file() and p.name != mio.RUN_MANIFEST)
    assert listed == on_disk and "report.json" in listed
    for rel in listed:
        os.utime(home / "run" / rel, ns=(OLD_MTIME_NS, OLD_MTIME_NS))
    status, _, err = run(capfd, *argv, "--force")
    assert status == 0, err
    assert all((home / "run" / rel).stat().st_mtime_ns != OLD_MTIME_NS for rel in listed)  # all replaced
    # a file of the user's among them: refused, and everything stays
    (home / "run" / "cube-emitter" / "mine.txt").write_text("mine")
    assert_refused(home, capfd, argv + ["--force"], "run", r"holds cube-emitter/mine\.txt")
    # a manifest that lists a path outside its folder is not obeyed
    (home / "run" / "cube-emitter" / "mine.txt").unlink()
    manifest = home / "run" / mio.RUN_MANIFEST
    manifest.write_text(json.dumps({"written_by": "mi-envmap", "files": listed + ["../keep.txt"]}))
    assert_refused(home, capfd, argv + ["--force"], mio.RUN_MANIFEST, r"outside the folder")


def test_1b2_analyze_force_replaces_its_own_heatmaps(home, capfd):
    argv = ["analyze", "--res", "4", "--params", "cube", "--out", "maps_out"]
    status, _, err = run(capfd, *argv)
    assert status == 0, err
    listed = json.loads((home / "maps_out" / mio.RUN_MANIFEST).read_text())["files"]
    assert "cube_solid_angle.png" in listed and len(listed) == 8
    for rel in listed:
        os.utime(home / "maps_out" / rel, ns=(OLD_MTIME_NS, OLD_MTIME_NS))
    assert_refused(home, capfd, argv, "maps_out", r"not empty; use --force")
    status, _, err = run(capfd, *argv, "--force")
    assert status == 0, err
    assert all((home / "maps_out" / rel).stat().st_mtime_ns != OLD_MTIME_NS for rel in listed)


def test_1c_demo_force_replaces_only_the_demos_files(home, capfd, monkeypatch):

    real_settings = sweep.demo_settings

    def tiny_settings(out, force=False, variant=None):  # the demo's own folder and files, at a tiny size
        return dataclasses.replace(real_settings(out, force, variant), res=(4, 8), spp=1, width=8, height=8,
                                   frames=2, params=("cube",), modes=("emitter",), jobs=1)

    monkeypatch.setattr(sweep, "demo_settings", tiny_settings)
    status, _, err = run(capfd, "demo", "--out", "demo")
    assert status == 0, err
    report = sorted((home / "demo" / "cells").glob("*/report.json"))[0]
    os.utime(report, ns=(OLD_MTIME_NS, OLD_MTIME_NS))
    status, _, err = run(capfd, "demo", "--out", "demo")  # an earlier demo's folder: resumed, nothing redone
    assert status == 0, err
    assert report.stat().st_mtime_ns == OLD_MTIME_NS
    status, _, err = run(capfd, "demo", "--out", "demo", "--force")
    assert status == 0, err
    assert report.stat().st_mtime_ns != OLD_MTIME_NS
    (report.parent / "mine.txt").write_text("mine")
    assert_refused(home, capfd, ["demo", "--out", "demo", "--force"], "demo", r"holds cells/.*/mine\.txt")


# --------------------------------------------- 2. all or nothing, folders made last
ALL_OR_NOTHING = [
    ("faces-one-target-is-a-folder", ["convert", "builtin:test", "faces/env.exr", "--to", "cube", "--res", "4",
                                      "--layout", "faces"], "faces/env_negy.exr", r"is a folder"),
    ("convert-onto-a-folder", ["convert", "builtin:test", "adir.exr", "--to", "cube", "--res", "4"],
     "adir.exr", r"is a folder"),
    ("convert-below-a-file", ["convert", "builtin:test", "keep.txt/env.exr", "--to", "cube", "--res", "4"],
     "keep.txt/env.exr", r"keep\.txt is a file"),
    ("render-onto-a-folder", ["render", "scenes/scene.xml", "-o", "adir.exr"], "adir.exr", r"is a folder"),
    ("capture-onto-a-folder", ["capture", "scenes/scene.xml", "--at", "0,0,0.5", "--to", "cube", "--res", "4",
                               "--spp", "1", "-o", "adir.exr"], "adir.exr", r"is a folder"),
    ("convert-bad-source-makes-no-folder", ["convert", "cut.exr", "new/sub/env.exr", "--to", "cube", "--res", "4"],
     "cut.exr", r"cannot read EXR"),
    ("compare-bad-source-makes-no-folder", ["compare", "scenes/scene.xml", "--out", "new", "--source", "cut.png",
                                            *TINY_COMPARE], "cut.png", r"corrupt or truncated"),
]


@pytest.mark.parametrize("argv, names, pattern", [c[1:] for c in ALL_OR_NOTHING],
                         ids=[c[0] for c in ALL_OR_NOTHING])
def test_2_nothing_is_written_unless_everything_can_be(home, capfd, argv, names, pattern):
    assert_refused(home, capfd, argv, names, pattern)


def test_2b_a_rename_that_fails_puts_every_old_face_back(home, capfd, monkeypatch):
    (home / "faces" / "env_negy.exr").rmdir()
    mio.write_map(home / "faces" / "env.exr", "cube", np.full((6, 4, 4, 3), 0.25, np.float32), "faces")
    for f in (home / "faces").iterdir():
        os.utime(f, ns=(OLD_MTIME_NS, OLD_MTIME_NS))
    real_replace, calls = os.replace, []

    def replace(src, dst):
        calls.append((src, dst))
        if len(calls) == 8:  # face 4's new file into place: the disk is full now
            raise OSError(28, "No space left on device", str(src))
        return real_replace(src, dst)

    monkeypatch.setattr(atomic.os, "replace", replace)
    assert_refused(home, capfd, ["convert", "builtin:test", "faces/env.exr", "--to", "cube", "--res", "4",
                                 "--layout", "faces"], "faces/env_negy.exr", r"No space left")
    assert len(calls) > 8  # the three faces already in place were put back


def test_2c_negative_control_the_snapshot_sees_a_replaced_face(home, capfd):
    """The check of test 2 fails when a face is replaced (the same write, unblocked)."""
    (home / "faces" / "env_negy.exr").rmdir()
    before = snapshot(home)
    status, _, err = run(capfd, "convert", "builtin:test", "faces/env.exr", "--to", "cube", "--res", "4",
                         "--layout", "faces")
    assert status == 0, err
    after = snapshot(home)
    assert after != before and after["faces/env_posx.exr"] != before["faces/env_posx.exr"]


# ---------------------------------------------- 3. the user's path, never a temporary
def _refuses_writes(folder: Path) -> bool:
    probe = folder / f".mi-envmap-probe-{os.getpid()}"
    try:
        os.close(os.open(probe, os.O_WRONLY | os.O_CREAT | os.O_EXCL))
    except OSError:
        return True
    probe.unlink()
    return False


def test_3_a_folder_that_refuses_writes(home, capfd):
    sysfs = Path("/sys")
    if not sysfs.is_dir() or not _refuses_writes(sysfs):
        pytest.skip("no folder here refuses writes to every user (/sys)")
    assert_refused(home, capfd, ["convert", "builtin:test", "/sys/mi-envmap-env.exr", "--to", "cube", "--res",
                                 "4"], "/sys/mi-envmap-env.exr", r"denied|read-only|Read-only|not permitted")


def test_3b_a_read_only_folder(home, capfd):
    locked = home / "locked"
    locked.mkdir()
    locked.chmod(0o555)
    try:
        if not _refuses_writes(locked):
            pytest.skip("this user (root) writes into read-only folders")
        assert_refused(home, capfd, ["convert", "builtin:test", "locked/env.exr", "--to", "cube", "--res", "4"],
                       "locked/env.exr", r"Permission denied")
    finally:
        locked.chmod(0o755)


def test_3c_a_failed_exr_write_names_the_target(home, capfd, monkeypatch):
    def failing_writer(rgb, attributes):
        def write(tmp):
            Path(tmp).write_bytes(b"half")
            raise RuntimeError(f"Cannot write image file {tmp}. No space left on device")
        return write

    monkeypatch.setattr(images, "_exr_writer", failing_writer)
    assert_refused(home, capfd, ["convert", "builtin:test", "out.exr", "--to", "cube", "--res", "4"],
                   "out.exr", r"out\.exr: cannot write the file: Cannot write image file out\.exr")


# ------------------------------------------------------------ 4. one line, exit 2
ONE_LINE = [
    ("truncated-exr", ["convert", "cut.exr", "out.exr", "--to", "cube", "--res", "4"], "cut.exr",
     r"cannot read EXR file"),
    ("truncated-png", ["convert", "cut.png", "out.exr", "--to", "cube", "--res", "4"], "cut.png",
     r"corrupt or truncated"),
    ("truncated-jpeg", ["convert", "cut.jpg", "out.exr", "--to", "cube", "--res", "4"], "cut.jpg",
     r"corrupt or truncated"),
    ("one-pixel-sphere-map", ["convert", "one.png", "out.exr", "--to", "cube", "--res", "4", "--in-param",
                              "sphere"], "one.png", r"sphere: resolution must be"),
    ("render-truncated-scene", ["render", "scenes/trunc.xml", "-o", "out.exr"], "scenes/trunc.xml",
     r"not a readable XML scene \(unclosed token: line 8"),
    ("compare-texturing-truncated-scene", ["compare-texturing", "scenes/trunc.xml", "--out", "new"],
     "scenes/trunc.xml", r"not a readable XML scene"),
    ("compare-truncated-scene", ["compare", "scenes/trunc.xml", "--out", "new", *TINY_COMPARE],
     "scenes/trunc.xml", r"not a readable XML"),
    ("render-unused-parameter", ["render", "scenes/scene.xml", "-o", "out.exr", "-D", "nosuch=1"],
     "scenes/scene.xml", r"unused parameters.*nosuch"),
    ("render-zero-width", ["render", "scenes/scene.xml", "-o", "out.exr", "-D", "width=0"], "scenes/scene.xml",
     r"the film is 0 x 8 pixels"),
    ("render-unknown-conductor", ["render", "scenes/badmat.xml", "-o", "out.exr"], "scenes/badmat.xml",
     r"reflectmap: Mitsuba's conductor refused material 'unobtainium'"),
    ("render-two-environments", ["render", "scenes/two_env.xml", "-o", "out.exr"], "scenes/two_env.xml",
     r"one environment"),
    ("compare-two-environments", ["compare", "scenes/two_env.xml", "--out", "new", "--source", "builtin:test",
                                  *TINY_COMPARE], "scenes/two_env.xml", r"2 environment emitters"),
    ("render-negative-scale", ["render", "scenes/negscale.xml", "-o", "out.exr"], "scenes/negscale.xml",
     r"'scale' must be >= 0"),
    ("render-nan-scale", ["render", "scenes/nanscale.xml", "-o", "out.exr"], "scenes/nanscale.xml",
     r"'scale' must be a finite number"),
    ("render-missing-map", ["render", "scenes/missing_map.xml", "-o", "out.exr"], "nothere.exr",
     r"nothere\.exr: no such file"),
    ("render-empty-filename", ["render", "scenes/empty_name.xml", "-o", "out.exr"], "scenes/empty_name.xml",
     r"'filename' is empty"),
    ("convert-empty-source", ["convert", "", "out.exr", "--to", "cube", "--res", "4"], None,
     r"empty file name"),
    ("compare-empty-source", ["compare", "scenes/scene.xml", "--out", "new", "--source", "", *TINY_COMPARE],
     None, r"the source is empty"),
]


@pytest.mark.parametrize("argv, names, pattern", [c[1:] for c in ONE_LINE], ids=[c[0] for c in ONE_LINE])
def test_4_every_mistake_is_one_line_with_status_2(home, capfd, argv, names, pattern):
    assert_refused(home, capfd, argv, names, pattern)


def test_4b_negative_control_openexr_prints_on_the_truncated_file(home, capfd):
    """The truncated EXR of case 'truncated-exr' makes OpenEXR print on the file descriptors
    (so that case proves that mi-envmap hides it)."""
    import OpenEXR

    with pytest.raises(Exception):
        with OpenEXR.File(str(home / "cut.exr"), separate_channels=True) as f:
            f.channels()
    out, err = capfd.readouterr()
    assert "cut.exr" in out + err


def test_4c_our_bug_is_still_an_internal_error(capfd, monkeypatch):
    """Exit 1 stays for bugs: a TypeError raised while handling an InputError is not
    reported as the InputError."""
    def buggy(args):
        try:
            raise InputError("a mistake of the user's")
        except InputError:
            raise TypeError("a bug in the handler")

    monkeypatch.setattr(cli_analyze, "run", buggy)
    status, _, err = run(capfd, "analyze")
    assert_one_line(status, err, None, r"internal error: TypeError: a bug in the handler", want_status=1)


# ------------------------------------------------------------------ 5. bounded work
BOUNDED = [
    ("convert-samples", ["convert", "builtin:test", "out.exr", "--to", "cube", "--res", "4", "--samples", "100000"],
     r"samples per texel axis must be an integer in 1 \.\. 64 .*, got 100000"),
    ("convert-resolution", ["convert", "builtin:test", "out.exr", "--to", "cube", "--res", "100000"],
     r"at most 16384, got 100000"),
    ("convert-memory", ["convert", "builtin:test", "out.exr", "--to", "cube", "--res", "16384"],
     r"bake of cube at N = 16384 .* needs about 240\.0 GiB of memory; 8\.0 GiB are available"),
    ("analyze-memory", ["analyze", "--res", "8192", "--params", "latlong"], r"analysis of latlong .* needs about"),
    ("capture-resolution", ["capture", "scenes/scene.xml", "--at", "0,0,0.5", "--to", "cube", "--res", "100000",
                            "-o", "out.exr"], r"at most 16384"),
    ("capture-rays", ["capture", "scenes/scene.xml", "--at", "0,0,0.5", "--to", "cube", "--res", "64", "--spp",
                      "2000000", "-o", "out.exr"], r"rays, more than one render can trace"),
    ("compare-resolution", ["compare", "scenes/scene.xml", "--out", "new", "--res", "100000"], r"at most 16384"),
    ("render-rays", ["render", "scenes/scene.xml", "-o", "out.exr", "--spp", "100000000"],
     r"scenes/scene\.xml: 64 pixels x 100000000 samples"),
    ("emitter-plugin-memory", ["render", "scenes/scene.xml", "-o", "out.exr", "-D", "res=16384"],
     r"scenes/scene\.xml: latlong_envmap: parameter 'resolution': bake of latlong .* needs about"),
]


@pytest.mark.parametrize("argv, pattern", [c[1:] for c in BOUNDED], ids=[c[0] for c in BOUNDED])
def test_5_too_much_work_is_refused_at_once(home, capfd, monkeypatch, argv, pattern):
    monkeypatch.setattr(limits, "available_memory", lambda: 8 * 2**30)  # the same on every machine
    start = time.perf_counter()
    assert_refused(home, capfd, argv, None, pattern)
    assert time.perf_counter() - start < 5.0


def test_5b_available_memory_is_this_machines():
    meminfo = Path("/proc/meminfo")
    if not meminfo.is_file():
        pytest.skip("no /proc/meminfo")
    total = int(re.search(r"MemTotal:\s+(\d+) kB", meminfo.read_text()).group(1)) * 1024
    assert 0 < limits.available_memory() <= total


# ------------------------------------------------------------------ 6. Ctrl-C
def _start(cwd: Path, *argv, tmpdir: Path | None = None) -> subprocess.Popen:
    """``mi-envmap ARGV`` in a process of its own (its temporary folder ``tmpdir``, if given)."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    if tmpdir is not None:
        env["TMPDIR"] = str(tmpdir)
    return subprocess.Popen([sys.executable, "-m", "mi_envmap", *map(str, argv)], cwd=cwd, env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)


def _catches_sigterm(proc: subprocess.Popen) -> bool:
    """Whether ``proc`` catches SIGTERM: its command's handlers of Ctrl-C and SIGTERM are
    in place (Python alone catches only SIGINT), so that a signal sent now reaches them
    however slowly the process started (a fixed sleep does not, on a loaded machine)."""
    status = Path(f"/proc/{proc.pid}/status")
    if not status.parent.parent.joinpath("self", "status").is_file():
        pytest.skip("no /proc to read a process's caught signals from")
    try:
        caught = int(re.search(r"SigCgt:\s*([0-9a-f]+)", status.read_text()).group(1), 16)
    except OSError:  # it ended meanwhile
        return False
    return bool(caught >> (signal.SIGTERM - 1) & 1)


def _interrupt(proc: subprocess.Popen, timeout: float = 60.0, signum=signal.SIGINT) -> tuple[int, str]:
    proc.send_signal(signum)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        raise
    return proc.returncode, err


def _temporaries(folder: Path) -> list[Path]:
    """Temporary files and private subfolders of temporaries under ``folder``."""
    return [p for p in folder.rglob("*") if ".tmp" in p.name or p.name.startswith(atomic.SCRATCH_PREFIX)]


def test_6_ctrl_c_in_a_long_bake(home):
    """A bake whose kernel runs for minutes: Python never sees the signal inside it, the
    watcher ends the process after the grace period."""
    before = snapshot(home)
    proc = _start(home, "convert", "builtin:test", "big.exr", "--to", "cube", "--res", "512", "--samples", "64")
    _wait_for(proc, lambda: _catches_sigterm(proc), "its signal handlers")
    time.sleep(3.0)  # then into the bake's kernel
    assert proc.poll() is None, "the bake ended before Ctrl-C"
    start = time.perf_counter()
    status, err = _interrupt(proc)
    # the kernel alone runs on for 20-40 s here; the watcher ends it after its 2 s grace
    assert time.perf_counter() - start < 8.0
    assert_one_line(status, err, None, r"^mi-envmap: error: interrupted$", want_status=130)
    assert snapshot(home) == before


def test_6b_ctrl_c_in_the_middle_of_a_comparison(home):
    proc = _start(home, "compare", "scenes/scene.xml", "--out", "run", "--width", "32", "--height", "32",
                  "--res", "8", "--spp", "4", "--frames", "3")
    manifest = home / "run" / mio.RUN_MANIFEST
    deadline = time.monotonic() + 120
    while not manifest.exists() and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert proc.poll() is None, "the comparison ended before Ctrl-C"
    status, err = _interrupt(proc)
    assert_one_line(status, err, None, r"^mi-envmap: error: interrupted$", want_status=130)
    assert not (home / "run" / "report.json").exists()
    assert _temporaries(home) == []
    listed = set(json.loads(manifest.read_text())["files"])
    present = {p.relative_to(home / "run").as_posix() for p in (home / "run").rglob("*") if p.is_file()}
    assert present - {mio.RUN_MANIFEST} <= listed  # a rerun with --force may replace all of it


def _interrupt_in_a_finalizer() -> bool:
    """Send SIGINT from inside a finalizer (where matplotlib frees its figures); True if a
    KeyboardInterrupt reached the code that follows."""
    class FreedDuringCtrlC:
        def __del__(self):
            signal.raise_signal(signal.SIGINT)

    try:
        FreedDuringCtrlC()
        end = time.monotonic() + 1.0
        while time.monotonic() < end:
            pass
    except KeyboardInterrupt:
        return True
    return False


@pytest.mark.filterwarnings("ignore::pytest.PytestUnraisableExceptionWarning")  # the control's
def test_6b2_ctrl_c_in_a_finalizer_is_delivered_again_and_silently(capfd):
    from mi_envmap.cli.common import interrupt_flag

    with interrupt_flag(stop_stuck=False) as seen:
        assert _interrupt_in_a_finalizer() and seen
    assert "Exception ignored" not in capfd.readouterr().err
    # negative control: with Python's own handler the interrupt is lost there
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        assert not _interrupt_in_a_finalizer()
    finally:
        signal.signal(signal.SIGINT, previous)


def test_6c_ctrl_c_in_a_capture(home):
    before = snapshot(home)
    proc = _start(home, "capture", "scenes/scene.xml", "--at", "0,0,0.5", "--to", "cube", "--res", "128",
                  "--spp", "4096", "-o", "probe.exr")
    _wait_for(proc, lambda: _catches_sigterm(proc), "its signal handlers")
    time.sleep(3.0)  # then into the capture's kernels
    assert proc.poll() is None, "the capture ended before Ctrl-C"
    status, err = _interrupt(proc)
    assert_one_line(status, err, None, r"^mi-envmap: error: interrupted$", want_status=130)
    assert snapshot(home) == before


# ----------------------------------------------------- 7. Radiance HDR, bounded memory
HDR_PEAK = """
import resource, sys
import mitsuba as mi
from mi_envmap import io
base = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
rgb = io.read_image(sys.argv[1])
print(rgb.shape[0], rgb.shape[1], (resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - base) * 1024)
"""


def test_7_radiance_hdr_decodes_in_bounded_memory(tmp_path):
    """A 2048 x 1024 run-length coded panorama (24 MiB decoded) decodes with a peak of
    under twice the decoded image on top of the interpreter (the hand-written decoder
    that came before needed about 10 times)."""
    import mitsuba as mi

    h, w = 1024, 2048
    rng = np.random.default_rng(3)
    image = np.broadcast_to(np.linspace(0.1, 4.0, w, dtype=np.float32)[None, :, None], (h, w, 3)).copy()
    image[: h // 2] *= 1.0 + 0.1 * rng.random((h // 2, w, 1), dtype=np.float32)
    path = tmp_path / "pano.hdr"
    mi.Bitmap(image).write(str(path))
    assert path.stat().st_size < h * w * 4  # run-length coded
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    result = subprocess.run([sys.executable, "-c", HDR_PEAK, str(path)], capture_output=True, text=True,
                            env=env, timeout=120)
    assert result.returncode == 0, result.stderr
    rows, cols, grown = (int(x) for x in result.stdout.split())
    assert (rows, cols) == (h, w)
    decoded = h * w * 3 * 4
    assert grown < 2 * decoded, f"peak grew by {grown / decoded:.1f} x the decoded image"
    np.testing.assert_array_equal(mio.read_image(path), np.array(mi.Bitmap(str(path))))


def test_7b_a_tiny_hdr_that_claims_a_huge_image_is_refused_unread(tmp_path):
    path = tmp_path / "liar.hdr"
    path.write_bytes(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n-Y 100000 +X 200000\n" + b"\x02\x02" * 8)
    with pytest.raises(InputError, match=r"liar\.hdr: corrupt Radiance HDR file: truncated"):
        mio.read_image(path)


# ---------------------------------- 8. no symbolic link followed, temporaries of our own
#: A sweep as small as it goes (the refused ones never render).
SWEEP_SIZE = ["--modes", "emitter", "--sources", "builtin:test", "--spp", "1", "--width", "8", "--height", "8",
              "--frames", "2"]
TINY_SWEEP = ["--res", "4", "8", "--params", "cube", *SWEEP_SIZE]


def _user_folder(home: Path) -> Path:
    """A folder of the user's, outside every output folder."""
    (home / "user").mkdir(exist_ok=True)
    (home / "user" / "thesis.txt").write_text("four years of work\n")
    import OpenEXR  # an EXR of another program's: no mark of mi-envmap in its header

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    with OpenEXR.File(header, {"RGB": np.full((4, 8, 3), 0.5, np.float32)}) as f:
        f.write(str(home / "user" / "render.exr"))
    return home / "user"


def _earlier_run(folder: Path, files: dict, command: str | None = None) -> None:
    """An earlier run's folder, as mi-envmap leaves it: ``files`` and a manifest listing them."""
    folder.mkdir(parents=True, exist_ok=True)
    for rel, text in files.items():
        if text is not None:
            (folder / rel).parent.mkdir(parents=True, exist_ok=True)
            (folder / rel).write_text(text)
    manifest = {"written_by": "mi-envmap", "files": sorted(files)} | ({"command": command} if command else {})
    (folder / mio.RUN_MANIFEST).write_text(json.dumps(manifest))


def link_in_the_manifest(home):
    """OUT/link is a link to the user's folder, and the manifest lists link/thesis.txt."""
    _earlier_run(home / "run", {"report.json": "{}", "link/thesis.txt": None})
    (home / "run" / "link").symlink_to(_user_folder(home))


def subfolder_a_link(home):
    """OUT/cube-emitter (a folder compare writes) is a link to the user's folder; no manifest."""
    (home / "run").mkdir()
    (home / "run" / "cube-emitter").symlink_to(_user_folder(home))


def cells_a_link(home):
    """OUT/cells (where a sweep writes its cells) is a link to the user's folder."""
    (home / "sw").mkdir()
    (home / "sw" / "cells").symlink_to(_user_folder(home))


def manifest_a_link(home):
    """The manifest itself is a link to a user's file."""
    (home / "run").mkdir()
    (home / "run" / mio.RUN_MANIFEST).symlink_to(_user_folder(home) / "thesis.txt")


def out_a_link_loop(home):
    (home / "loop").symlink_to(home / "loop")


def out_a_dangling_link(home):
    (home / "dangling").symlink_to(home / "nowhere")


def users_file_named_like_a_temporary(home):
    """An earlier sweep's folder, and a user's backup whose name the old temporaries'
    pattern matched (``.report.html.<8 hex>.tmp.bak``)."""
    _earlier_run(home / "sw", {"report.html": "<html>"}, command="sweep")
    (home / "sw" / ".report.html.20251221.tmp.bak").write_text("my backup\n")


FOLLOW = [
    ("compare-force-through-a-listed-link", link_in_the_manifest,
     ["compare", "scenes/scene.xml", "--out", "run", "--force", *TINY_COMPARE], "run",
     r"holds link, a symbolic link; mi-envmap never writes or removes anything through one"),
    ("compare-into-a-subfolder-that-is-a-link", subfolder_a_link,
     ["compare", "scenes/scene.xml", "--out", "run", "--force", *TINY_COMPARE], "run",
     r"holds cube-emitter, a symbolic link"),
    ("sweep-cells-a-link", cells_a_link, ["sweep", "scenes/scene.xml", "--out", "sw", *TINY_SWEEP], "sw",
     r"holds cells, a symbolic link"),
    ("sweep-force-cells-a-link", cells_a_link, ["sweep", "scenes/scene.xml", "--out", "sw", "--force",
                                                *TINY_SWEEP], "sw", r"holds cells, a symbolic link"),
    ("analyze-manifest-a-link", manifest_a_link, ["analyze", "--res", "4", "--params", "cube", "--out", "run",
                                                  "--force"], "run", r"holds \.mi-envmap-run, a symbolic link"),
    ("compare-out-a-symlink-loop", out_a_link_loop, ["compare", "scenes/scene.xml", "--out", "loop",
                                                     *TINY_COMPARE], "loop", r"a loop of symbolic links"),
    ("analyze-out-a-dangling-link", out_a_dangling_link, ["analyze", "--res", "4", "--params", "cube", "--out",
                                                          "dangling"], "dangling", r"a symbolic link to nothing"),
    ("sweep-rerun-keeps-a-file-named-like-a-temporary", users_file_named_like_a_temporary,
     ["sweep", "scenes/scene.xml", "--out", "sw", *TINY_SWEEP], "sw",
     r"holds \.report\.html\.20251221\.tmp\.bak, which mi-envmap did not write"),
]


@pytest.mark.parametrize("setup, argv, names, pattern", [c[1:] for c in FOLLOW], ids=[c[0] for c in FOLLOW])
def test_8_no_symbolic_link_is_followed_and_no_users_file_taken_for_a_temporary(home, capfd, setup, argv,
                                                                               names, pattern):
    setup(home)
    assert_refused(home, capfd, argv, names, pattern)


def test_8b_negative_control_without_the_links_force_removes_the_listed_files(home):
    """The cases of test 8 can fail: where a real folder stands in for the link, --force
    removes the listed file (the user's, through the link, before); a file named like a
    temporary that the manifest lists goes; a subfolder that is a real folder is written."""
    _earlier_run(home / "run", {"report.json": "{}", "link/thesis.txt": "listed"})
    _earlier_run(home / "sw", {"report.html": "<html>", ".report.html.20251221.tmp.bak": "listed"}, "sweep")
    for out in ("run", "sw"):
        folder = mio.OutputFolder(home / out, force=True)
        with folder:
            mio.write_bytes_atomic(folder.path / "cube-emitter" / "render.exr", b"new")
        assert sorted(p.name for p in (home / out).rglob("*") if p.is_file()) == [mio.RUN_MANIFEST, "render.exr"]


def test_8c_a_link_made_after_the_check_is_not_written_through(home):
    user = _user_folder(home)
    before = snapshot(user)
    folder = mio.OutputFolder(home / "run")
    with folder:
        mio.write_bytes_atomic(folder.path / "report.json", b"{}")
        (folder.path / "cube-emitter").symlink_to(user)
        with pytest.raises(InputError, match=r"run: cube-emitter is a symbolic link; mi-envmap never writes"):
            mio.write_bytes_atomic(folder.path / "cube-emitter" / "render.exr", b"new")
        (folder.path / "cube-emitter").unlink()
        mio.write_bytes_atomic(folder.path / "cube-emitter" / "render.exr", b"new")  # control: a real folder
    assert snapshot(user) == before
    assert (home / "run" / "cube-emitter" / "render.exr").read_bytes() == b"new"


def test_8d_temporaries_lie_in_a_private_subfolder_the_manifest_names(home):
    """While a run writes, its temporaries lie in OUT/.mi-envmap-tmp-<random token>, which
    its manifest names; a killed run's leftovers there go when the next run starts, and
    nothing else is taken for one."""
    seen = []
    folder = mio.OutputFolder(home / "run")
    with folder:
        mio.write_atomic([(folder.path / "a" / "report.json", lambda tmp: seen.append(tmp) or tmp.write_text("{}"))])
        manifest = json.loads((folder.path / mio.RUN_MANIFEST).read_text())
    scratch = home / "run" / manifest["temporaries"]
    assert seen[0].parent == scratch and re.fullmatch(r"\.mi-envmap-tmp-[0-9a-f]{16}", scratch.name)
    assert not scratch.exists() and not (home / "run" / mio.LOCK_FILE).exists()
    scratch.mkdir()  # as a killed run leaves it
    (scratch / "0123456789abcdef.json").write_text("half")
    again = mio.OutputFolder(home / "run", force=True)
    with again:
        mio.write_bytes_atomic(again.path / "a" / "report.json", b"{}")
    assert not scratch.exists()
    assert sorted(p.relative_to(home / "run").as_posix() for p in (home / "run").rglob("*") if p.is_file()) == [
        mio.RUN_MANIFEST, "a/report.json"]


# ------------------------------- 9. single-file outputs: only our own files, never an input
def users_exr(home):
    _user_folder(home)  # user/render.exr: an EXR mi-envmap did not write


def scene_naming_a_map(home):
    """A scene whose environment is the map file maps/env.exr (written by mi-envmap, so
    only the input rule protects it)."""
    emitter = '<emitter type="latlong_envmap"><string name="filename" value="../maps/env.exr"/></emitter>'
    (home / "scenes" / "with_map.xml").write_text(scene_text(emitter))
    os.utime(home / "scenes" / "with_map.xml", ns=(OLD_MTIME_NS, OLD_MTIME_NS))


def scene_including_a_map(home):
    """A scene that includes a file whose emitter names the map file maps/env.exr."""
    emitter = '<emitter type="latlong_envmap"><string name="filename" value="../maps/env.exr"/></emitter>'
    (home / "scenes" / "part.xml").write_text(f'<scene version="3.0.0">{emitter}</scene>')
    (home / "scenes" / "includes.xml").write_text(scene_text('<include filename="part.xml"/>'))


SINGLE_FILE = [
    ("convert-onto-a-users-exr", users_exr, ["convert", "builtin:test", "user/render.exr", "--to", "cube", "--res",
                                             "4"], "user/render.exr", r"exists and mi-envmap did not write it; use --force"),
    ("convert-onto-a-users-png", None, ["convert", "builtin:test", "full.png", "--to", "cube", "--res", "4"],
     "full.png", r"mi-envmap did not write it"),
    ("convert-onto-its-own-input", None, ["convert", "env.exr", "env.exr", "--to", "latlong", "--res", "4",
                                          "--force"], "env.exr", r"is env\.exr, an input of this command"),
    ("convert-onto-its-input-by-another-name", None, ["convert", "maps/../env.exr", "./env.exr", "--to", "latlong",
                                                      "--res", "4", "--force"], "env.exr", r"an input of this command"),
    ("convert-onto-a-face-of-its-input", None, ["convert", "faces/env_posx.exr", "faces/env_negx.exr", "--to",
                                                "latlong", "--res", "4", "--force"], "faces/env_negx.exr",
     r"an input of this command"),
    ("render-onto-a-users-exr", users_exr, ["render", "scenes/scene.xml", "-o", "user/render.exr"],
     "user/render.exr", r"mi-envmap did not write it"),
    ("render-onto-the-scenes-map", scene_naming_a_map, ["render", "scenes/with_map.xml", "-o", "maps/env.exr",
                                                        "--force"], "maps/env.exr", r"an input of this command"),
    ("render-onto-a-map-an-include-names", scene_including_a_map, ["render", "scenes/includes.xml", "-o",
                                                                   "maps/env.exr", "--force"], "maps/env.exr",
     r"an input of this command"),
    ("capture-onto-a-users-exr", users_exr, ["capture", "scenes/scene.xml", "--at", "0,0,0.5", "--to", "cube",
                                             "--res", "4", "--spp", "1", "-o", "user/render.exr"],
     "user/render.exr", r"mi-envmap did not write it"),
    ("capture-onto-the-scenes-map", scene_naming_a_map, ["capture", "scenes/with_map.xml", "--at", "0,0,0.5",
                                                         "--to", "cube", "--res", "4", "--spp", "1", "-o",
                                                         "maps/env.exr", "--force"], "maps/env.exr",
     r"an input of this command"),
]


@pytest.mark.parametrize("setup, argv, names, pattern", [c[1:] for c in SINGLE_FILE],
                         ids=[c[0] for c in SINGLE_FILE])
def test_9_single_file_outputs_replace_only_their_own_files_and_never_an_input(home, capfd, setup, argv,
                                                                             names, pattern):
    if setup is not None:
        setup(home)
    assert_refused(home, capfd, argv, names, pattern)


def test_9b_negative_control_their_own_outputs_and_force_are_replaced(home, capfd):
    """The refusals of test 9 can fail: an earlier output of mi-envmap (convert's, render's)
    is replaced without --force, a user's file with --force, and the same command onto
    another file than its input writes."""
    users_exr(home)
    mitsuba_exr = home / "user" / "render.exr"
    assert not mio.written_by_mi_envmap(mitsuba_exr) and mio.written_by_mi_envmap(home / "env.exr")
    commands = [["convert", "builtin:test", "env.exr", "--to", "cube", "--res", "4"],
                ["convert", "builtin:test", "user/render.exr", "--to", "cube", "--res", "4", "--force"],
                ["convert", "env.exr", "env2.exr", "--to", "latlong", "--res", "4"],
                ["render", "scenes/scene.xml", "-o", "out.png"],
                ["render", "scenes/scene.xml", "-o", "out.png"]]  # its own earlier output
    for argv in commands:
        before = snapshot(home)
        status, _, err = run(capfd, *argv)
        assert status == 0, err
        target = home / argv[2 if argv[0] == "convert" else 3]
        assert snapshot(home).get(target.relative_to(home).as_posix()) != before.get(
            target.relative_to(home).as_posix())
        assert mio.written_by_mi_envmap(target)
    # a file mi-envmap cannot mark (JPEG, Radiance HDR) is never taken for one of its own
    status, _, err = run(capfd, "render", "scenes/scene.xml", "-o", "out.jpg")
    assert status == 0, err
    assert_refused(home, capfd, ["render", "scenes/scene.xml", "-o", "out.jpg"], "out.jpg", r"did not write it")


# ------------------------------- 10. one run per folder, SIGTERM, workers end with their sweep
def _hold_lock(folder: Path):
    """Lock ``folder`` as a run in another process would (the open lock file, to be closed)."""
    import fcntl

    folder.mkdir(exist_ok=True)
    lock = open(folder / mio.LOCK_FILE, "w")
    fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    lock.write("4242\n")
    lock.flush()
    os.utime(folder / mio.LOCK_FILE, ns=(OLD_MTIME_NS, OLD_MTIME_NS))
    return lock


MESH = str(ROOT / "scenes" / "meshes" / "shape_torus.ply")
LOCKED = [
    ("compare", ["compare", "scenes/scene.xml", "--out", "run", "--force", *TINY_COMPARE]),
    ("sweep", ["sweep", "scenes/scene.xml", "--out", "run", *TINY_SWEEP]),
    ("demo", ["demo", "--out", "run", "--force"]),
    ("analyze", ["analyze", "--res", "4", "--params", "cube", "--out", "run", "--force"]),
    ("compare-texturing", ["compare-texturing", MESH, "--out", "run", "--force", "--methods", "cube"]),
    ("polycube", ["polycube", MESH, "--out", "run", "--force"]),
]


@pytest.mark.parametrize("argv", [c[1] for c in LOCKED], ids=[c[0] for c in LOCKED])
def test_10_a_folder_another_run_holds_is_refused_at_once(home, capfd, argv):
    lock = _hold_lock(home / "run")
    try:
        start = time.perf_counter()
        assert_refused(home, capfd, argv, "run", r"another mi-envmap run \(process 4242\) is writing into this "
                                                 r"folder; wait for it to end or choose another folder")
        assert time.perf_counter() - start < 5.0  # before any work
    finally:
        lock.close()
    # negative control: once the other run ended, the same folder is accepted
    status, _, err = run(capfd, "analyze", "--res", "4", "--params", "cube", "--out", "run", "--force")
    assert status == 0, err
    assert not (home / "run" / mio.LOCK_FILE).exists()


def _wait_for(proc: subprocess.Popen, ready, what: str, timeout: float = 180.0) -> None:
    """Wait until ``ready()`` while ``proc`` runs (AssertionError if it ends first)."""
    deadline = time.monotonic() + timeout
    while not (done := ready()) and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.05)
    assert done, f"no {what} within {timeout:.0f} s" if proc.poll() is None else \
        f"the run ended before {what}: {proc.stderr.read()}"


def _listed_and_present(out: Path) -> tuple[set, set]:
    listed = set(json.loads((out / mio.RUN_MANIFEST).read_text())["files"])
    present = {p.relative_to(out).as_posix() for p in out.rglob("*") if p.is_file()} - {mio.RUN_MANIFEST}
    return listed, present


CONCURRENT = [
    ("compare", ["compare", "scenes/scene.xml", "--out", "run", "--force", "--width", "32", "--height", "32",
                 "--res", "8", "--spp", "4", "--frames", "3", "--params", "cube", "latlong", "--modes", "emitter"]),
    ("sweep", ["sweep", "scenes/scene.xml", "--out", "run", *TINY_SWEEP]),
]


@pytest.mark.slow  # two runs each, one in a process of its own
@pytest.mark.parametrize("argv", [c[1] for c in CONCURRENT], ids=[c[0] for c in CONCURRENT])
def test_10b_a_second_run_into_the_same_folder_is_refused_and_the_first_stays_whole(home, capfd, argv):
    first = _start(home, *argv)
    try:
        _wait_for(first, (home / "run" / mio.RUN_MANIFEST).exists, "its first file")
        status, _, err = run(capfd, *argv)
        assert_one_line(status, err, "run", r"another mi-envmap run \(process \d+\) is writing into this folder")
        assert first.wait(timeout=300) == 0, first.stderr.read()
    finally:
        first.kill()
    listed, present = _listed_and_present(home / "run")
    assert present == listed and "report.json" in {Path(rel).name for rel in listed}
    rerun = argv if argv[0] == "sweep" else argv[:5] + TINY_COMPARE  # the sweep resumes: nothing to compute
    status, _, err = run(capfd, *rerun)  # the first's folder accepts a rerun
    assert status == 0, err
    assert _listed_and_present(home / "run")[0] == _listed_and_present(home / "run")[1]


def test_10c_sigterm_while_a_map_is_written(home):
    """SIGTERM while the temporary of a large map is being written (it lives for seconds
    there): status 143, one line, and the temporary is gone."""
    before = snapshot(home)
    proc = _start(home, "convert", "builtin:test", "big.exr", "--to", "cube", "--res", "1024", "--samples", "1")
    _wait_for(proc, lambda: bool(_temporaries(home)), "temporary of big.exr")
    status, err = _interrupt(proc, signum=signal.SIGTERM)
    assert_one_line(status, err, None, r"^mi-envmap: error: terminated$", want_status=143)
    assert snapshot(home) == before  # no .big.exr.*.tmp.exr, no big.exr


def test_10d_sigterm_in_the_middle_of_a_comparison(home, capfd):
    proc = _start(home, "compare", "scenes/scene.xml", "--out", "run", "--width", "32", "--height", "32",
                  "--res", "8", "--spp", "4", "--frames", "3")
    _wait_for(proc, (home / "run" / mio.RUN_MANIFEST).exists, "its first file")
    status, err = _interrupt(proc, signum=signal.SIGTERM)
    assert_one_line(status, err, None, r"^mi-envmap: error: terminated$", want_status=143)
    assert _temporaries(home) == [] and not (home / "run" / mio.LOCK_FILE).exists()
    listed, present = _listed_and_present(home / "run")
    assert present <= listed and "report.json" not in present
    status, _, err = run(capfd, "compare", "scenes/scene.xml", "--out", "run", "--force", *TINY_COMPARE)
    assert status == 0, err


SLOW_WRITE = """
import sys, time
from pathlib import Path
from mi_envmap import io
def write(tmp):
    tmp.write_text("half")
    print("writing", flush=True)
    time.sleep(60)
io.write_atomic([(Path(sys.argv[1]), write)])
"""


def test_10e_negative_control_python_alone_leaves_a_temporary_on_sigterm(home):
    """What test 10c and 10d rule out happens without mi-envmap's handler: a write killed
    by SIGTERM leaves its temporary beside the target."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.Popen([sys.executable, "-c", SLOW_WRITE, str(home / "big.exr")], env=env,
                            stdout=subprocess.PIPE, text=True)
    try:
        assert proc.stdout.readline().strip() == "writing"
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=60) == -signal.SIGTERM
    finally:
        proc.kill()
    assert [p.name for p in _temporaries(home)] and re.fullmatch(r"\.big\.exr\.mi-envmap-[0-9a-f]{16}\.tmp\.exr",
                                                                 _temporaries(home)[0].name)


def _workers(pid: int) -> list[int]:
    """The processes ``pid`` started (their parent is ``pid``), zombies left out."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                state, parent = (entry / "stat").read_text().rsplit(")", 1)[1].split()[:2]
            except (OSError, ValueError):
                continue
            if int(parent) == pid and state != "Z":
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        return (Path("/proc") / str(pid) / "stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _ended(pids, timeout: float = 30.0) -> bool:
    deadline = time.monotonic() + timeout
    while any(_alive(p) for p in pids) and time.monotonic() < deadline:
        time.sleep(0.1)
    return not any(_alive(p) for p in pids)


def _ignores_ctrl_c(pid: int) -> bool:
    """Whether process ``pid`` ignores SIGINT (what :func:`mi_envmap.jobs.pool.end_with_parent`
    does first)."""
    try:
        status = (Path("/proc") / str(pid) / "status").read_text()
    except OSError:
        return False
    ignored = int(re.search(r"^SigIgn:\s*([0-9a-f]+)", status, re.M).group(1), 16)
    return bool(ignored >> (signal.SIGINT - 1) & 1)


#: A sweep whose cells run in two workers.
WORKER_SWEEP = ["sweep", "scenes/scene.xml", "--out", "sw", "--res", "4", "8", "--params", "cube", "--modes",
                "emitter", "--spp", "4", "--width", "32", "--height", "32", "--frames", "3", "--jobs", "2"]


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc")
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM, signal.SIGKILL], ids=["SIGINT", "SIGTERM", "SIGKILL"])
def test_10f_a_sweeps_workers_end_with_it_however_it_ends(home, signum):
    """Stopped while its two workers compute their cells (each in a temporary folder),
    a sweep leaves no worker running; stopped by SIGINT or SIGTERM, also no temporary
    folder and no lock; after SIGKILL its folder is taken again at once."""
    (home / "tmp").mkdir()
    proc = _start(home, *WORKER_SWEEP, tmpdir=home / "tmp")
    try:
        def computing():
            workers = [p for p in _workers(proc.pid) if _ignores_ctrl_c(p)]
            return len(workers) == 2 and list((home / "tmp").glob("mi-envmap-sweep-*/mi-envmap-cell-*"))

        _wait_for(proc, computing, "two workers computing cells")
        workers = [p for p in _workers(proc.pid) if _ignores_ctrl_c(p)]
        proc.send_signal(signum)
        status = proc.wait(timeout=60)
        assert _ended(workers), f"workers {workers} outlived the sweep ({signal.Signals(signum).name})"
    finally:
        proc.kill()
    if signum == signal.SIGKILL:  # nothing of the sweep's runs after it
        SweepFolder(home / "sw").release()
        return
    err = proc.stderr.read()
    assert_one_line(status, err.strip().splitlines()[-1], None,
                    "interrupted" if signum == signal.SIGINT else "terminated", want_status=128 + signum)
    assert list((home / "tmp").iterdir()) == []  # no mi-envmap-sweep-* or mi-envmap-cell-* folder
    assert _temporaries(home / "sw") == [] and not (home / "sw" / mio.LOCK_FILE).exists()


BOUND_WORKER = """
import concurrent.futures, multiprocessing, os, sys, time
from mi_envmap.jobs.pool import end_with_parent
if __name__ == "__main__":
    bound = dict(initializer=end_with_parent, initargs=(os.getpid(),)) if sys.argv[1] == "bound" else {}
    pool = concurrent.futures.ProcessPoolExecutor(1, mp_context=multiprocessing.get_context("spawn"), **bound)
    print(pool.submit(os.getpid).result(), flush=True)  # its initializer has run
    pool.submit(time.sleep, 120)
    time.sleep(120)
"""


@pytest.mark.skipif(not Path("/proc/self/stat").is_file(), reason="needs /proc")
@pytest.mark.parametrize("how", ["bound", "unbound"])
def test_10g_a_worker_ends_when_its_parent_is_killed_and_without_end_with_parent_it_does_not(how):
    """The mechanism of test 10f, and its negative control: a spawned worker outlives its
    parent's SIGKILL unless it ran :func:`mi_envmap.jobs.pool.end_with_parent`."""
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    parent = subprocess.Popen([sys.executable, "-c", BOUND_WORKER, how], env=env, stdout=subprocess.PIPE, text=True)
    worker = None
    try:
        worker = int(parent.stdout.readline())
        parent.kill()
        parent.wait(timeout=30)
        if how == "bound":
            assert _ended([worker], timeout=10.0)
        else:
            time.sleep(2 * pool.PARENT_POLL)
            assert _alive(worker), "the control: an unbound worker outlives its parent"
    finally:
        parent.kill()
        if worker is not None and _alive(worker):
            os.kill(worker, signal.SIGKILL)
# ------------------------------------------------------ 11. a sweep's cache cannot lie


@pytest.fixture(scope="module")
def swept(tmp_path_factory):
    """A tiny sweep's folder, computed once (each test alters a copy)."""
    out = tmp_path_factory.mktemp("swept") / "sweep"
    assert cli.main(["sweep", str(ROOT / "scenes" / "mirror_sphere.xml"), "--out", str(out), *TINY_SWEEP]) == 0
    return out


def _edit_rmse(path: Path) -> None:
    """Multiply every rmse in a compare report by 1000 (a hand edit that stays valid JSON)."""
    doc = json.loads(path.read_text())

    def scale(node):
        if isinstance(node, dict):
            return {k: ({**v, "value": v["value"] * 1000} if k == "rmse" and isinstance(v, dict)
                        and isinstance(v.get("value"), float) else scale(v)) for k, v in node.items()}
        return [scale(v) for v in node] if isinstance(node, list) else node

    edited = scale(doc)
    assert edited != doc
    path.write_text(json.dumps(edited))


ALTERED_CELLS = [
    ("report-edited-by-hand", lambda cell: _edit_rmse(cell / "report.json"),
     r"report\.json does not match its checksum"),
    ("report-truncated", lambda cell: (cell / "report.json").write_bytes((cell / "report.json").read_bytes()[:100]),
     r"report\.json does not match its checksum"),
    ("report-missing", lambda cell: (cell / "report.json").unlink(), r"report\.json is missing"),
    ("record-truncated", lambda cell: (cell / "cell.json").write_text('{"key": '),
     r"its record cell\.json is missing or unreadable"),
    ("cell-folder-removed", lambda cell: shutil.rmtree(cell),
     r"its record cell\.json is missing or unreadable"),
]


def _rerun(capfd, out: Path):
    status, stdout, err = run(capfd, "sweep", ROOT / "scenes" / "mirror_sphere.xml", "--out", out, *TINY_SWEEP)
    assert status == 0, err
    return stdout, [line for line in err.splitlines() if line.startswith("mi-envmap:")]


@pytest.mark.parametrize("alter, pattern", [c[1:] for c in ALTERED_CELLS], ids=[c[0] for c in ALTERED_CELLS])
def test_11_an_altered_cell_is_computed_again_with_one_warning(swept, tmp_path, capfd, alter, pattern):
    out = tmp_path / "sweep"
    shutil.copytree(swept, out)
    cell = sorted((out / "cells").iterdir())[0]
    original = json.loads((cell / "report.json").read_text())
    alter(cell)
    stdout, lines = _rerun(capfd, out)
    assert len(lines) == 1 and lines[0].startswith(f"mi-envmap: warning: {cell}: "), lines
    assert re.search(pattern, lines[0]) and "computing the cell" in lines[0], lines[0]
    assert "1 cell(s) computed, 1 from the cache" in stdout
    again = json.loads((cell / "report.json").read_text())
    assert again["configurations"] == original["configurations"]  # the same seeds: the same figures
    assert _rerun(capfd, out)[1] == []  # and now intact


def test_11a_negative_control_without_the_check_the_edited_cell_is_reused(swept, tmp_path, capfd, monkeypatch):
    """The check of test 8 is what catches the edit: with it off, the edited figures are
    reused as they are (what the sweep did before)."""

    out = tmp_path / "sweep"
    shutil.copytree(swept, out)
    cell = sorted((out / "cells").iterdir())[0]
    _edit_rmse(cell / "report.json")
    edited = (cell / "report.json").read_bytes()
    monkeypatch.setattr(sweep, "stored_cell_fault", lambda cell, folder: None)
    stdout, lines = _rerun(capfd, out)
    assert lines == [] and "0 cell(s) computed, 2 from the cache" in stdout
    assert (cell / "report.json").read_bytes() == edited


INCLUDING_SCENE = scene_text(ENVIRONMENT, bsdf=MIRROR).replace(
    '<shape type="sphere" id="ball">', '<include filename="parts/objects.xml"/>\n    <shape type="sphere" id="ball">')
OBJECTS = """<scene version="3.0.0">
    <include filename="floor.xml"/>
    <shape type="ply"><string name="filename" value="$mesh"/></shape>
</scene>"""
FLOOR = """<scene version="3.0.0"><shape type="rectangle"><bsdf type="diffuse">
    <texture type="bitmap" name="reflectance"><string name="filename" value="wood.png"/></texture>
</bsdf></shape></scene>"""


def _including_scene(folder: Path) -> Path:
    """A scene that includes parts/objects.xml, which names a mesh (through a $default of
    the scene) and includes floor.xml, which names a texture."""
    (folder / "parts").mkdir(parents=True)
    scene = folder / "scene.xml"
    scene.write_text(INCLUDING_SCENE.replace('<default name="res" value="4"/>',
                                             '<default name="res" value="4"/>\n    <default name="mesh" value="parts/bunny.ply"/>'))
    (folder / "parts" / "objects.xml").write_text(OBJECTS)
    (folder / "parts" / "floor.xml").write_text(FLOOR)
    (folder / "parts" / "bunny.ply").write_bytes(b"ply mesh 1")
    (folder / "parts" / "wood.png").write_bytes(b"png texture 1")
    return scene


@pytest.mark.parametrize("changed", ["parts/objects.xml", "parts/floor.xml", "parts/bunny.ply", "parts/wood.png"])
def test_11b_a_cells_key_covers_every_file_the_scene_reaches(tmp_path, changed, monkeypatch):
    from mi_envmap.mitsuba import scene as mscene
    from mi_envmap.jobs import keys as jobs_keys
    from mi_envmap.sweep import cells as sweep_cells

    scene = _including_scene(tmp_path)
    settings = sweep.SweepSettings(scenes=(str(scene),), out=str(tmp_path / "out"), res=(4, 8),
                                   params=("cube",), modes=("emitter",))
    keys = lambda: [c.key for c in sweep_cells.plan(settings, "llvm_ad_rgb")[1]]  # noqa: E731
    before = keys()
    assert sorted(jobs_keys.scene_files(str(scene))) == ["parts/bunny.ply", "parts/floor.xml",
                                                           "parts/objects.xml", "parts/wood.png"]
    target = tmp_path / changed
    target.write_bytes(target.read_bytes() + b" ")
    assert not set(keys()) & set(before)
    # negative control: a key over the scene's own names only (the old key) misses it
    own_names = mscene.reached_files
    monkeypatch.setattr(mscene, "reached_files", lambda path: own_names(path)[:1])
    unchanged = keys()
    target.write_bytes(target.read_bytes() + b" ")
    assert keys() == unchanged


# ------------------------------------------- 12. every value checked before the work
CHECKED_FIRST = [
    # (id, argv, named path or None, pattern, control: an accepted value of the same check)
    ("sweep-res-3-4-same-maps", ["sweep", "scenes/scene.xml", "--out", "new", "--res", "3", "4",
                                 "--params", "cube", "latlong", *SWEEP_SIZE],
     None, r"--res 3 4: every budget gives the same maps \(cube N = 4, latlong N = 6\)",
     lambda: _sweep_check(res=(4, 8), params=("cube", "latlong"))),
    ("sweep-res-7-8-one-map-twice", ["sweep", "scenes/scene.xml", "--out", "new", "--res", "7", "8", "--params",
                                     "cube", "latlong", *SWEEP_SIZE],
     None, r"--res 7 and 8 give cube the same resolution N = 8", lambda: _sweep_check(res=(6, 8))),
    ("sweep-params-twice", ["sweep", "scenes/scene.xml", "--out", "new", "--res", "4", "8", "--params", "cube",
                            "cube", *SWEEP_SIZE], None, r"--params: cube given twice",
     lambda: _sweep_check(params=("cube", "latlong"))),
    ("compare-params-twice", ["compare", "scenes/scene.xml", "--out", "new", *TINY_COMPARE, "--params", "cube",
                              "cube"], None, r"--params: cube given twice",
     lambda: _compare_unique(("cube", "latlong"))),
    ("compare-modes-twice", ["compare", "scenes/scene.xml", "--out", "new", *TINY_COMPARE, "--modes", "emitter",
                             "emitter"], None, r"--modes: emitter given twice",
     lambda: _compare_unique(("emitter", "reflectmap"), "modes")),
    ("sweep-res-as-typed", ["sweep", "scenes/scene.xml", "--out", "new", "--res", "4", "99999999999999999999",
                            "--params", "cube"], None, r"at most 16384, got 99999999999999999999$",
     lambda: _sweep_check(res=(4, 16384), params=("cube",))),
    ("compare-res-as-typed", ["compare", "scenes/scene.xml", "--out", "new", "--res", "99999999999999999999"],
     None, r"--res must be at most 16384 .*, got 99999999999999999999$", None),
    ("lut-count", ["lut", "--count", "1000000000000"], None,
     r"--count must be an integer in 1 \.\. 4,294,967,295, got 1000000000000",
     lambda: limits.check_count(1 << 18, "--count")),
    ("lut-count-memory", ["lut", "--count", "1000000000"], None,
     r"--count 1,000,000,000 needs about 178\.8 GiB of memory; 8\.0 GiB are available",
     lambda: limits.check_count(1 << 24, "--count")),
    ("polycube-samples", ["polycube", str(ROOT / "scenes" / "meshes" / "shape_torus.ply"), "--out", "new",
                          "--samples", "100000"], None, r"the occupancy of [\d,]+ cells at 100000\^3 inside tests",
     None),
    ("compare-texturing-texels", ["compare-texturing", str(ROOT / "scenes" / "meshes" / "shape_torus.ply"),
                                  "--out", "new", "--texels", "1000000000000"], None,
     r"--texels must be an integer in 1 \.\. 4,294,967,295 texels, got 1000000000000",
     lambda: limits.check_texel_budget(1 << 16, "--texels")),
    ("compare-texturing-texel-memory", ["compare-texturing", str(ROOT / "scenes" / "meshes" / "shape_torus.ply"),
                                        "--out", "new", "--texels", "1000000000"], None,
     r"--texels 1,000,000,000: a bake of that many texels needs about", None),
    ("capture-negative-seed", ["capture", "scenes/scene.xml", "--at", "0,0,0.5", "--to", "cube", "--res", "4",
                               "--spp", "1", "--seed", "-5", "-o", "out.exr"], None,
     r"--seed must be an integer in 0 \.\. 4294967295, got -5", lambda: limits.check_seed(5)),
    ("render-seed-beyond-32-bits", ["render", "scenes/scene.xml", "-o", "out.exr", "--seed", str(2**32)], None,
     r"--seed must be an integer in 0 \.\. 4294967295, got 4294967296", lambda: limits.check_seed(2**32 - 1)),
    *[(f"sunsky-{option}-{value}", ["convert", f"builtin:sunsky?{option}={value}", "out.exr", "--to", "latlong",
                                    "--res", "8"], None,
       rf"builtin:sunsky\?{option}={value}: {option} must be a finite number, got {value}",
       lambda: _sunsky(azimuth="45", elevation="10", turbidity="3"))
      for option, value in (("azimuth", "inf"), ("azimuth", "nan"), ("azimuth", "-inf"), ("elevation", "nan"),
                            ("turbidity", "inf"))],
    ("compare-source-sunsky-nan", ["compare", "scenes/scene.xml", "--out", "new", "--source",
                                   "builtin:sunsky?azimuth=nan", *TINY_COMPARE], None,
     r"azimuth must be a finite number, got nan", None),
    ("scalar-variant", ["--variant", "scalar_rgb", "analyze", "--res", "4", "--params", "cube"], None,
     r"Mitsuba variant 'scalar_rgb': mi_envmap needs a JIT RGB variant", lambda: _variant_ok("llvm_ad_rgb")),
    ("spectral-variant", ["--variant", "llvm_ad_spectral", "lut", "--count", "16"], None,
     r"Mitsuba variant 'llvm_ad_spectral': mi_envmap needs a JIT RGB variant", None),
    # Mitsuba's parser segfaulted on this one (20,000 nested twosided BSDFs)
    ("render-20000-nested-twosided", ["render", "scenes/nested.xml", "-o", "out.exr"], "scenes/nested.xml",
     r"scenes/nested\.xml: line \d+: a twosided BSDF inside another twosided BSDF",
     lambda: _xml_ok(nested_bsdfs(1))),
    ("render-100-deep-blend", ["render", "scenes/deep.xml", "-o", "out.exr"], "scenes/deep.xml",
     r"scenes/deep\.xml: line \d+: elements nested more than 64 deep", lambda: _xml_ok(nested_bsdfs(50, "blend"))),
    ("render-nesting-in-an-include", ["render", "scenes/includes_nested.xml", "-o", "out.exr"], "nested_part.xml",
     r"a twosided BSDF inside another", None),
    ("compare-nesting", ["compare", "scenes/nested.xml", "--out", "new", *TINY_COMPARE], "scenes/nested.xml",
     r"a twosided BSDF inside another", None),
]


def _sweep_check(res=(4, 8), params=("cube",)):
    from mi_envmap.sweep import cells as sweep_cells

    assert sweep_cells.check_resolutions(res, params) == tuple(sorted(res))


def _compare_unique(names, option="params"):
    from mi_envmap import compare

    compare.check_unique(option, names)


def _sunsky(**options):
    from mi_envmap.maps import sources

    sources.check_source("builtin:sunsky?" + "&".join(f"{k}={v}" for k, v in options.items()))


def _variant_ok(name):
    from mi_envmap import _runtime

    assert _runtime.is_package_variant(name)


def _xml_ok(bsdf):
    from mi_envmap.mitsuba.scene import check_scene_xml

    check_scene_xml(scene_text(bsdf=bsdf), "control.xml")


@pytest.mark.parametrize("argv, names, pattern, control", [c[1:] for c in CHECKED_FIRST],
                         ids=[c[0] for c in CHECKED_FIRST])
def test_12_every_value_is_checked_before_the_work_it_sizes(home, capfd, monkeypatch, argv, names, pattern,
                                                           control):
    monkeypatch.setattr(limits, "available_memory", lambda: 8 * 2**30)  # the same on every machine
    start = time.perf_counter()
    assert_refused(home, capfd, argv, names, pattern)
    assert time.perf_counter() - start < 10.0  # refused before the work, not after it
    if control is not None:  # the same check lets an acceptable value through
        control()


def test_12a_negative_control_a_nested_scene_the_check_lets_through_reaches_mitsuba(home):
    """Without the nesting check, the nested twosided BSDFs of case
    'render-20000-nested-twosided' reach Mitsuba's parser (whose crash a test process
    cannot survive: only the check's verdict is shown here), and what the check passes
    Mitsuba loads."""
    from mi_envmap.mitsuba import scene as mscene

    with pytest.raises(InputError, match="twosided BSDF inside another"):
        mscene.check_scene_xml((home / "scenes" / "nested.xml").read_bytes(), "nested.xml")
    mscene.check_scene_xml(scene_text(bsdf=nested_bsdfs(1)), "one.xml")
    mscene.load_string(scene_text(bsdf=nested_bsdfs(1)), "one.xml")


def test_12b_a_utf16_scene_renders_as_its_utf8_twin(home, capfd):
    """Mitsuba's parser reads UTF-16 with a byte-order mark; so does every reader of ours
    (it was a UnicodeDecodeError, status 1)."""
    text = (home / "scenes" / "scene.xml").read_text()
    (home / "scenes" / "utf16.xml").write_bytes(text.encode("utf-16"))
    with pytest.raises(UnicodeDecodeError):  # the control: not UTF-8 bytes
        (home / "scenes" / "utf16.xml").read_bytes().decode("utf-8")
    for name in ("scene", "utf16"):
        status, _, err = run(capfd, "render", f"scenes/{name}.xml", "-o", f"{name}.exr", "--spp", "1")
        assert status == 0, err
    # each render bakes the scene's map file anew, whose float64 atomic sums add in an order
    # that varies: a texel may round to another float32
    np.testing.assert_allclose(mio.read_image(home / "utf16.exr"), mio.read_image(home / "scene.exr"),
                               rtol=2e-6, atol=0)
    # bytes that are no UTF-16 after its mark: one line
    (home / "scenes" / "bad16.xml").write_bytes(b"\xff\xfe<\x00s\x00\x00\xd8")
    status, _, err = run(capfd, "render", "scenes/bad16.xml", "-o", "bad.exr")
    assert_one_line(status, err, "scenes/bad16.xml", r"not a readable XML scene|not UTF-16 text")


def test_12d_finite_texels_near_float32_max_bake_to_finite_texels(home, capfd):
    """Texels of 3e38 (finite) were blamed on the output file when the bake's float32 sums
    overflowed; the power-keeping bake sums in float64 and writes a finite map."""
    status, _, err = run(capfd, "convert", "huge.exr", "out.exr", "--to", "cube", "--res", "4")
    assert status == 0, err
    texels = np.asarray(mio.read_map(home / "out.exr").texels)
    assert np.isfinite(texels).all() and texels.max() > 1e38


def test_12c_a_full_disk_names_the_file(home, capfd, monkeypatch):
    """A write into a full disk (the kernel's own ENOSPC: /dev/full) names the target; the
    error Python raises there names no file at all (the control)."""
    def full_disk_writer(rgb, attributes):
        def write(tmp):
            with open("/dev/full", "wb", buffering=0) as f:
                f.write(b"exr bytes")
        return write

    if not Path("/dev/full").exists():
        pytest.skip("no /dev/full")
    with pytest.raises(OSError) as raw:
        full_disk_writer(None, None)(None)
    assert raw.value.errno == 28 and raw.value.filename is None
    monkeypatch.setattr(images, "_exr_writer", full_disk_writer)
    assert_refused(home, capfd, ["convert", "builtin:test", "out.exr", "--to", "cube", "--res", "4"],
                   "out.exr", r"^mi-envmap: error: out\.exr: No space left on device$")


# ------------------------------------ 13. --scheduler: given up on within its timeout
def _serve(behaviour: str, deadline: float = 30.0):
    """A loopback TCP server on a free port, in a daemon thread that stops by itself after
    ``deadline`` seconds: ``silent`` accepts and never answers; ``garbage`` answers what
    it reads with bytes that are not Dask's protocol. Returns its address."""
    import socket
    import threading

    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    server.settimeout(0.2)
    end = time.monotonic() + deadline
    held = []

    def serve():
        while time.monotonic() < end:
            try:
                conn, _ = server.accept()
            except socket.timeout:
                continue
            held.append(conn)
            if behaviour == "garbage":
                conn.settimeout(2.0)
                try:
                    conn.recv(4096)
                    conn.sendall(b"MemoryError 3.07 EiB\n" * 4)
                except OSError:
                    pass
        for conn in held:
            conn.close()
        server.close()

    threading.Thread(target=serve, daemon=True).start()
    return f"tcp://127.0.0.1:{server.getsockname()[1]}"


SCHEDULERS = [
    ("accepts-and-never-answers", lambda: _serve("silent"), r"no Dask scheduler answered within 5 s"),
    ("answers-garbage", lambda: _serve("garbage"), r"what answered there is not a Dask scheduler"),
    ("name-that-does-not-resolve", lambda: "tcp://no-such-scheduler.invalid:8786",
     r"the name 'no-such-scheduler\.invalid' does not resolve"),
    ("port-out-of-range", lambda: "tcp://127.0.0.1:99999", r"not a scheduler address \(port 99999"),
    ("unknown-scheme", lambda: "gopher://127.0.0.1:70", r"not a scheduler address \(unknown scheme 'gopher'"),
]


@pytest.mark.parametrize("address, pattern", [c[1:] for c in SCHEDULERS], ids=[c[0] for c in SCHEDULERS])
def test_13_a_bad_scheduler_is_one_line_within_its_timeout(home, capfd, monkeypatch, address, pattern):
    import socket


    real_lookup = socket.getaddrinfo

    def offline_lookup(host, *args, **kwargs):  # no name server is asked: loopback only
        if host.endswith(".invalid"):
            raise socket.gaierror(socket.EAI_NONAME, "Name or service not known")
        return real_lookup(host, *args, **kwargs)

    monkeypatch.setattr(socket, "getaddrinfo", offline_lookup)
    where = address()
    start = time.perf_counter()
    assert_refused(home, capfd, ["sweep", "scenes/scene.xml", "--out", "new", *TINY_SWEEP, "--scheduler", where],
                   where, pattern)
    assert time.perf_counter() - start < sweep.SCHEDULER_TIMEOUT + 8.0


def test_13a_negative_control_dasks_own_handshake_waits_on_a_silent_peer():
    """Dask's connect alone does not give up on a peer that accepts and never answers
    (what hung the sweep): still waiting after twice its own timeout."""
    import asyncio

    from distributed.comm import connect

    async def attempt():
        try:
            await asyncio.wait_for(connect(_serve("silent", deadline=10.0), timeout=1.0), 3.0)
        except asyncio.TimeoutError:
            return "still waiting"
        return "answered"

    assert asyncio.run(attempt()) == "still waiting"


def test_13b_a_scheduler_lost_mid_sweep_is_one_line(monkeypatch):
    """The client's futures cancelled by a lost scheduler (what distributed raises once its
    reconnection gives up) end the sweep with one error of ours naming the scheduler."""
    from distributed.client import FutureCancelledError

    from mi_envmap.errors import MiEnvmapError
    from mi_envmap.jobs import cluster

    class LostFuture:
        def result(self):
            raise FutureCancelledError("run_cell-1", reason="scheduler-connection-lost")

    class Client:
        loop = None

        def submit(self, *args, **kwargs):
            return LostFuture()

        def cancel(self, futures):
            raise AssertionError("a lost scheduler cannot cancel")

    monkeypatch.setattr("distributed.as_completed", lambda futures, loop=None: iter(futures))
    with pytest.raises(MiEnvmapError, match=r"--scheduler tcp://127\.0\.0\.1:8786: the scheduler was lost"):
        list(cluster.run_on_cluster(["cell"], Client(), "tcp://127.0.0.1:8786", lambda cell: cell))
    # the control: a cell's own error is not taken for a lost scheduler
    class FailingFuture:
        def result(self):
            raise InputError("a cell's own mistake")

    Client.submit = lambda self, *a, **k: FailingFuture()
    Client.cancel = lambda self, futures: None
    with pytest.raises(InputError, match="a cell's own mistake"):
        list(cluster.run_on_cluster(["cell"], Client(), "tcp://127.0.0.1:8786", lambda cell: cell))


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_13c_a_scheduler_killed_mid_sweep_is_one_line_within_its_timeout(home):
    """A real Dask scheduler and worker on the loopback; the scheduler killed once the
    first cell is in: one line, status 2, within the client's reconnection timeout (it
    was 26 lines of tracebacks and status 1); the cells done are kept. The control: the
    kill came in the middle (one cell done, not all)."""

    address = f"tcp://127.0.0.1:{_free_port()}"
    bin_dir = Path(sys.executable).parent
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    quiet = dict(stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env)
    scheduler = subprocess.Popen([str(bin_dir / "dask"), "scheduler", "--host", "127.0.0.1", "--port",
                                  address.rsplit(":", 1)[1], "--no-dashboard"], **quiet)
    worker = subprocess.Popen([str(bin_dir / "dask"), "worker", address, "--nthreads", "1", "--no-dashboard"],
                              **quiet)
    try:
        proc = _start(home, "sweep", "scenes/scene.xml", "--out", "run", "--res", "4", "8", "16", "32",
                      "--params", "cube", *SWEEP_SIZE, "--scheduler", address)
        deadline = time.monotonic() + 240
        while not list(home.glob("run/cells/*/cell.json")) and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.05)
        assert proc.poll() is None, proc.stderr.read()
        scheduler.kill()
        killed = time.monotonic()
        _, err = proc.communicate(timeout=sweep.SCHEDULER_TIMEOUT + 30)
        assert time.monotonic() - killed < sweep.SCHEDULER_TIMEOUT + 10
        progress = [line for line in err.splitlines() if line.startswith("[")]  # a line per cell done
        assert progress and all(re.fullmatch(r"\[\d/4\] .*: computed in [\d.]+ s", line) for line in progress)
        rest = "\n".join(line for line in err.splitlines() if line not in progress)
        assert_one_line(proc.returncode, rest, address, r"the scheduler was lost in the middle of the sweep")
        done = list(home.glob("run/cells/*/cell.json"))
        assert 1 <= len(done) < 4
    finally:
        for p in (scheduler, worker):
            p.kill()
            p.wait(timeout=30)
