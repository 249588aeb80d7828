"""Ctrl-C (SIGINT) and SIGTERM during ``generate`` and ``batch``: exit 130, nothing half-written.

A complete job is a report plus every output it lists; an interrupted batch may leave
complete jobs (a rerun skips them) and nothing else: no ``*.part`` temporary files, no
output without its report.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent

pytestmark = pytest.mark.skipif(sys.platform == "win32", reason="POSIX signals")


def start(*args, cwd=None):
    env = dict(os.environ, NO_COLOR="1", PYTHONPATH=str(ROOT))
    # a process group of its own (setsid), so that the whole group can be signalled as a terminal does
    return subprocess.Popen([sys.executable, "-m", "animtool", *args], stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, cwd=cwd, env=env, preexec_fn=os.setsid)


def wait_for(pred, timeout: float, what: str, proc=None) -> None:
    deadline = time.monotonic() + timeout
    while not pred():
        if proc is not None and proc.poll() is not None:
            pytest.fail(f"the process ended before {what}: {proc.returncode} {proc.stderr.read()}")
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(0.05)


def finish(proc, timeout: float = 60.0) -> tuple[int, str, str]:
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        pytest.fail(f"did not stop after the signal: {err}")
    return proc.returncode, out, err


def leftovers(d: Path) -> list[str]:
    """Temporary files and the local workers' staging folders."""
    return sorted(p.name for p in d.rglob("*") if p.name.endswith(".part") or ".part." in p.name
                  or p.name.startswith(".animtool-staging-"))


def assert_complete_or_absent(d: Path) -> list[str]:
    """Every job in ``d`` is complete (report + its outputs) or absent; returns the complete ones."""
    done = []
    reports = {p.stem: json.loads(p.read_text()) for p in d.glob("*__*.json")}
    for stem, rep in reports.items():
        for name in rep["outputs"]:
            assert (d / name).is_file(), (stem, name)
        done.append(stem)
    for p in d.iterdir():
        if p.name == "batch.json" or p.suffix == ".json":
            continue
        assert p.name.rsplit(".", 1)[0] in reports, f"{p.name} has no report: a half-finished job"
    return sorted(done)


def test_sigint_during_generate_leaves_nothing(tmp_path):
    out = tmp_path / "o"
    p = start("generate", "-o", str(out / "clip"), "--duration", "20", "--preview", cwd=tmp_path)
    # generate makes the output folder just before balancing 600 frames: seconds of work left
    wait_for(out.is_dir, 120, "the output folder", p)
    time.sleep(0.5)
    assert p.poll() is None, p.communicate()
    p.send_signal(signal.SIGINT)
    code, stdout, err = finish(p)
    assert code == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert stdout == ""
    assert list(out.iterdir()) == [], list(out.iterdir())


@pytest.mark.slow
@pytest.mark.parametrize("sig,group", [(signal.SIGINT, True), (signal.SIGINT, False), (signal.SIGTERM, False)],
                         ids=["ctrl-c", "sigint-parent-only", "sigterm"])
def test_interrupted_batch_keeps_finished_jobs_only_and_resumes(tmp_path, sig, group):
    out = tmp_path / "o"
    args = ("batch", "push-behind-30Ns", "push-front-30Ns", "push-behind-120Ns", "-o", str(out), "--jobs", "2",
            "--duration", "4", "--set", "push.duration_s=0.05")
    from animtool.batch import source_fingerprint

    source = source_fingerprint()
    p = start(*args, cwd=tmp_path)
    # signal as soon as the first job is committed: the others are mid-flight
    wait_for(lambda: out.is_dir() and any(out.glob("*__*.json")), 120, "the first finished job", p)
    if (out / "batch.json").exists():
        pytest.skip("every job finished before the signal (a very fast machine)")
    if group:
        os.killpg(p.pid, sig)  # what Ctrl-C in a terminal does: the workers get it too
    else:
        p.send_signal(sig)
    code, stdout, err = finish(p)
    if code == 0 and (out / "batch.json").exists():
        pytest.skip("every job finished before the signal was delivered (a loaded or very fast machine)")
    assert code == 130, err
    assert "interrupted" in err and "Traceback" not in err
    assert leftovers(out) == []
    done = assert_complete_or_absent(out)
    assert 1 <= len(done) <= 3
    # no worker is left behind writing anything
    time.sleep(1.0)
    assert leftovers(out) == [] and assert_complete_or_absent(out) == done
    # the rerun skips what finished and does the rest
    r = subprocess.run([sys.executable, "-m", "animtool", *args, "--json"], capture_output=True, text=True,
                       env=dict(os.environ, NO_COLOR="1", PYTHONPATH=str(ROOT)), timeout=300)
    if source_fingerprint() != source:  # the job hashes include the code: all would rerun
        pytest.skip("the animtool source changed while the test ran (someone is editing this checkout)")
    assert r.returncode == 0, r.stderr
    st = {j["job"]: j["status"] for j in json.loads(r.stdout)["jobs"]}
    assert {j for j, s in st.items() if s == "skipped"} == set(done)
    assert len(assert_complete_or_absent(out)) == 3
