"""Helpers shared by test files in different folders: the repository's root, the CLI run in
this process or in a fresh one, the one-line refusal check, a page drawn by headless Chromium,
and the Dr.Jit kernels a call launches. (Fixtures live in conftest.py; this module holds plain functions.)"""

from __future__ import annotations

import os
import pickle
import re
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from mi_envmap import cli

#: The repository's root.
ROOT = Path(__file__).resolve().parents[1]


def run_cli(capsys, *argv):
    """``mi-envmap ARGV`` in this process: (status, stdout, stderr)."""
    status = cli.main([str(a) for a in argv])
    out, err = capsys.readouterr()
    return status, out, err


def run_process(*argv, env=None):
    """``python -m mi_envmap ARGV`` in a fresh process."""
    full_env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    full_env.update(env or {})
    return subprocess.run([sys.executable, "-m", "mi_envmap", *map(str, argv)], capture_output=True,
                          text=True, cwd=ROOT, env=full_env, timeout=120)


#: The script of :func:`in_fresh_process`: argv = test module, function, variant, pickled
#: arguments, result file.
_FRESH_SCRIPT = """
import importlib.util, pickle, sys
from mi_envmap.mitsuba.registry import register
path, function, variant, arguments, result = sys.argv[1:]
register(variant)
sys.path[:0] = [str(__import__("pathlib").Path(path).parents[1])]  # tests/: support
spec = importlib.util.spec_from_file_location("fresh_test_module", path)
module = importlib.util.module_from_spec(spec)
spec.loader.exec_module(module)
with open(arguments, "rb") as f:
    value = getattr(module, function)(*pickle.load(f))
with open(result, "wb") as f:
    pickle.dump(value, f)
"""


def in_fresh_process(module_file, function: str, variant: str, *args, tmp_path: Path):
    """``function(*args)`` of the test module ``module_file`` in a fresh Python under
    ``variant`` (the package's plugins registered); the arguments and the result pickled.

    For renders in a scalar variant. Once Dr.Jit's kernel history has been on in a
    process (the kernel-count tests turn it on), Dr.Jit keeps the thread pool's task
    profiling on for good; every kernel is then queued, a render thread that waits for
    one inside a Python plugin's call runs another image block meanwhile (nanothread's
    waits help), that block calls the same plugin method again, and nanobind refuses
    the nested call ("tried to call a pure virtual function")."""
    arguments, result = tmp_path / "fresh_arguments.pkl", tmp_path / "fresh_result.pkl"
    arguments.write_bytes(pickle.dumps(args))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]))
    proc = subprocess.run([sys.executable, "-c", _FRESH_SCRIPT, str(module_file), function, variant,
                           str(arguments), str(result)], capture_output=True, text=True, cwd=ROOT,
                          env=env, timeout=600)
    assert proc.returncode == 0, proc.stderr[-4000:]
    return pickle.loads(result.read_bytes())


def assert_one_error_line(status, err, pattern=None):
    assert status == 2, err
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("mi-envmap: error: "), err
    assert "Traceback" not in err
    if pattern:
        assert re.search(pattern, lines[0]), lines[0]


def chromium() -> str | None:
    explicit = os.environ.get("MI_ENVMAP_CHROMIUM")
    if explicit:
        return explicit
    for name in ("chromium", "chromium-browser", "google-chrome", "google-chrome-stable"):
        found = shutil.which(name)
        if found:
            return found
    return None


def screenshot(page: Path, folder: Path, width: int, height: int) -> np.ndarray:
    """The (height, width, 3) int RGB pixels of ``page`` (an HTML file) as headless
    Chromium draws it, its profile and screenshot kept in ``folder``; skips the test
    where no Chromium is installed."""
    from PIL import Image

    browser = chromium()
    if browser is None:
        pytest.skip("no chromium on PATH (Debian: apt-get install chromium chromium-driver; "
                    "`make test` installs it via scripts/ensure-chromium.sh)")
    shot = folder / "shot.png"
    cmd = [browser, "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic",
           "--no-first-run", "--disable-background-networking", "--disable-component-update",
           "--disable-sync", "--hide-scrollbars", f"--user-data-dir={folder / 'profile'}",
           f"--screenshot={shot}", f"--window-size={width},{height}", page.as_uri()]
    proc = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert shot.is_file(), f"chromium wrote no screenshot (exit {proc.returncode}):\n{proc.stderr[-2000:]}"
    with Image.open(shot) as im:
        assert im.size == (width, height)
        return np.asarray(im.convert("RGB")).astype(int)


def launched_kernels(run) -> set:
    """Hashes of the JIT kernels that ``run()`` launches (Dr.Jit's kernel history)."""
    import drjit as dr
    flag = dr.flag(dr.JitFlag.KernelHistory)
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    try:
        dr.eval()
        dr.kernel_history()  # clears it
        dr.eval(run())
        dr.sync_thread()
        return {k["hash"] for k in dr.kernel_history() if k["type"] == dr.KernelType.JIT}
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, flag)
