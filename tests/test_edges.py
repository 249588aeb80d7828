"""Rough edges a new user hits: strict JSON, bad rigs and pushes, output folders, ``--set``
of a push's direction, raw mocap in ``check``, the check's verdict in ``generate``, the
Dask address, help and messages. Each runs the real CLI on real files."""

from __future__ import annotations

import io
import json
import math
import os
import re
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from cli_helpers import ROOT, animtool, assert_one_line_error

def _mocap_dir() -> Path:
    from animtool import paths

    shared = paths.shared_dir()
    return (shared / "data" / "mocap") if shared is not None else Path("/nonexistent")


MOCAP = _mocap_dir()


def _no_constants(name: str):
    raise ValueError(f"not strict JSON: {name}")


def strict(text: str):
    """``json.loads`` that refuses NaN and Infinity (what JavaScript's JSON.parse does)."""
    return json.loads(text, parse_constant=_no_constants)


def run(*args, timeout: float = 600):
    """The CLI as a user runs it (a subprocess, so that the C solvers' banners on file
    descriptor 1 are kept off stdout as in real use): (exit code, stdout, stderr)."""
    r = animtool(*args, timeout=timeout)
    return r.returncode, r.stdout, r.stderr


# ----------------------------------------------------------------------------- 1: strict JSON
def test_strict_json_serialiser_writes_null_for_non_finite():
    from animtool.jsonio import dumps

    text = dumps({"a": math.inf, "b": [math.nan, 1.5, np.float64("-inf")], "c": np.array([1.0, np.nan]),
                  "d": np.bool_(True), "e": np.int64(3)})
    assert strict(text) == {"a": None, "b": [None, 1.5, None], "c": [1.0, None], "d": True, "e": 3}


def test_generate_report_and_check_json_are_strict(tmp_path):
    code, out, err = run("generate", "-o", str(tmp_path / "c"), "--duration", "0.4", "--json")
    assert code == 0, err
    rep = strict(out)
    assert strict((tmp_path / "c.json").read_text()) == rep
    # an unbounded joint speed limit (inf in the preset) is null, not Infinity
    assert rep["settings"]["preset"]["balance"]["max_joint_speed_rad_s"] is None
    code, out, err = run("check", str(tmp_path / "c.bvh"), "--json")
    assert code in (0, 1), err
    ck = strict(out)
    # the first and last frames have no central difference: no ZMP there
    assert ck["per_frame"]["zmp_outside_m"][0] is None and ck["per_frame"]["zmp_outside_m"][-1] is None


@pytest.mark.slow
def test_fall_report_is_strict(tmp_path):
    """A fall (120 N s on a floor of friction 0.1: the feet cannot hold the shove): its
    report is strict JSON and its summary prints no ``nan``."""
    code, out, err = run("generate", "--push", "push-behind-120Ns", "--set", "balance.friction=0.1",
                         "-o", str(tmp_path / "f"), "--duration", "0.8", "--json")
    assert code == 0, err
    rep = strict(out)
    assert rep["outcome"] == "fell"
    assert "nan" not in err.lower()
    strict((tmp_path / "f.json").read_text())


def test_a_missing_margin_is_said_in_words():
    """A clip with no balanced frame (a fall at its first frame) has no ZMP margin: the
    summary says what that means instead of ``nan mm``."""
    
    from animtool import cli

    rep = {"outcome": "fell", "impulse_Ns": 30.0, "frames": 1, "fps": 30.0, "switch_time_s": 0.0,
           "switch_reason": "qp_infeasible", "metrics": {"zmp_margin_min_m": math.nan, "com_drop_max_m": 0.0},
           "steps": [], "fall_time_s": 0.0, "fall_reason": "no support"}
    import contextlib

    buf = io.StringIO()
    with contextlib.redirect_stderr(buf):
        cli.STATE.quiet = False
        cli._generate_summary(rep, "p", "humanoid")
    text = buf.getvalue()
    assert "nan" not in text and "ZMP margin min none (" in text and "fell" in text


def test_check_json_of_a_clip_with_no_push_is_strict(tmp_path):
    """``check --json`` of a retargeted walk (no report beside it) is strict JSON too."""
    code, out, err = run("generate", "-o", str(tmp_path / "c"), "--duration", "0.3", "-q")
    assert code == 0, err
    (tmp_path / "c.json").unlink()
    code, out, err = run("check", str(tmp_path / "c.bvh"), "--json")
    assert code in (0, 1), err
    strict(out)


# ----------------------------------------------------------------------------- 2: rig without a foot
def test_a_rig_without_a_foot_is_refused_before_anything_runs(tmp_path):
    text = (ROOT / "rigs" / "humanoid.yaml").read_text()
    lines = [ln for ln in text.splitlines() if not ln.startswith("  RightFoot:")]
    assert len(lines) == len(text.splitlines()) - 1
    rig = tmp_path / "one_foot.yaml"
    rig.write_text("\n".join(lines) + "\n")
    out = tmp_path / "o"
    t0 = time.perf_counter()
    r = animtool("generate", "--rig", str(rig), "-o", str(out / "c"))
    assert_one_line_error(r, "RightFoot", "contact")
    assert time.perf_counter() - t0 < 60
    assert not out.exists() or list(out.iterdir()) == []
    # a batch refuses it before any job runs, as it refuses other bad input
    r = animtool("batch", "push-behind-30Ns", "--rig", str(rig), "-o", str(tmp_path / "b"))
    assert_one_line_error(r, "RightFoot", "contact")
    assert not (tmp_path / "b").exists() or not any((tmp_path / "b").glob("*.bvh"))


# ----------------------------------------------------------------------------- 3: a push that never acts
@pytest.mark.parametrize("start", ["100", "3", "3.0"])
def test_a_push_at_or_after_the_clip_end_is_refused(tmp_path, start):
    code, out, err = run("generate", "--set", f"push.start_s={start}", "-o", str(tmp_path / "c"))
    assert code == 2
    assert err.count("\n") == 1 and "animtool: error:" in err and f"{float(start):g} s" in err and "3 s" in err
    assert list(tmp_path.iterdir()) == []


def test_the_report_gives_the_impulse_that_acted_within_the_clip(tmp_path):
    # 300 N from 0.45 s for 0.1 s on a 0.5 s clip: 0.05 s of it acts, 15 N s
    code, out, err = run("generate", "--set", "push.start_s=0.45", "--duration", "0.5", "-o", str(tmp_path / "c"),
                         "--json")
    assert code == 0, err
    rep = strict(out)
    assert rep["impulse_Ns"] == pytest.approx(15.0, abs=1e-6)
    assert "(15.0 Ns)" in err


@pytest.mark.parametrize("profile", ["constant", "half-sine"])
def test_impulse_between_matches_the_integral_of_the_force(profile):
    from animtool.push import PushSpec

    p = PushSpec(force_vector_N=(120.0, 50.0, 0.0), start_s=0.3, duration_s=0.2, body="Hips", point_m=(0, 0, 0),
                 profile=profile)
    t = np.linspace(0.0, 0.42, 200001)
    f = np.array([np.linalg.norm(p.force_at(x)) for x in t])
    numeric = float(np.sum(0.5 * (f[1:] + f[:-1]) * np.diff(t)))
    assert p.impulse_between_Ns(0.0, 0.42) == pytest.approx(numeric, rel=1e-3)
    assert p.impulse_between_Ns(0.0, 10.0) == pytest.approx(p.impulse_Ns)
    assert p.impulse_between_Ns(0.6, 10.0) == 0.0


# ----------------------------------------------------------------------------- 4: -o DIR/
@pytest.mark.parametrize("form", ["slash", "existing"])
def test_output_folder_writes_the_preset_names_inside(tmp_path, form):
    d = tmp_path / "outdir"
    if form == "existing":
        d.mkdir()
        arg = str(d)
    else:
        arg = str(d) + "/"
    code, out, err = run("generate", "-o", arg, "--duration", "0.3", "-q")
    assert code == 0, err
    names = sorted(p.name for p in d.iterdir())
    assert names == ["push-behind-30Ns.bvh", "push-behind-30Ns.json", "push-behind-30Ns.usda"]
    assert not (tmp_path / "outdir.bvh").exists()


# ----------------------------------------------------------------------------- 5: a bad Dask address
@pytest.mark.parametrize("address", ["notanaddress", "tcp://127.0.0.1:1"])
def test_a_bad_scheduler_address_fails_fast_in_one_line(tmp_path, address):
    pytest.importorskip("distributed")
    t0 = time.perf_counter()
    r = animtool("batch", "push-behind-30Ns", "--scheduler", address, "-o", str(tmp_path / "b"), timeout=60)
    assert time.perf_counter() - t0 < 15  # Python and Dask's import included; the connection try is 3 s at most
    assert_one_line_error(r, address)
    assert "Exception ignored" not in r.stderr


# ----------------------------------------------------------------------------- 6: --set of a push's direction
def test_set_direction_replaces_from_and_from_replaces_direction(tmp_path):
    code, out, err = run("generate", "--set", "push.direction_deg=45", "--duration", "0.3", "-o", str(tmp_path / "a"),
                         "--json", "-q")
    assert code == 0, err
    F = strict(out)["settings"]["preset"]["push_resolved"]["force_vector_N"]
    assert np.degrees(np.arctan2(F[1], F[0])) == pytest.approx(45.0)
    preset = tmp_path / "dir.yaml"
    preset.write_text((ROOT / "presets" / "push-behind-30Ns.yaml").read_text().replace("from: behind",
                                                                                        "direction_deg: 30"))
    assert "direction_deg: 30" in preset.read_text()
    code, out, err = run("generate", "--push", str(preset), "--set", "push.from=left", "--duration", "0.3",
                         "-o", str(tmp_path / "b"), "--json", "-q")
    assert code == 0, err
    F = strict(out)["settings"]["preset"]["push_resolved"]["force_vector_N"]
    assert F[1] < 0 and abs(F[0]) < 1e-9  # pushed from the left: towards the character's right


def test_set_errors_name_the_set_not_the_preset_file(tmp_path):
    r = animtool("generate", "--set", "push.force_N=-5", "-o", str(tmp_path / "c"))
    assert_one_line_error(r, "--set push.force_N=-5", "must be > 0")
    assert ".yaml" not in r.stderr
    # an error of the file itself still names the file and line
    bad = tmp_path / "bad.yaml"
    bad.write_text((ROOT / "presets" / "push-behind-30Ns.yaml").read_text().replace("duration_s: 0.1",
                                                                                     "duration_s: -1", 1))
    r = animtool("generate", "--push", str(bad), "-o", str(tmp_path / "d"))
    assert_one_line_error(r, "bad.yaml:", "duration_s")


# ----------------------------------------------------------------------------- 7: check on raw mocap
@pytest.mark.skipif(not (MOCAP / "cmu_16_15_walk_daz43.bvh").exists(), reason="no mocap clips")
@pytest.mark.parametrize("map_args", [(), ("--map", "daz")], ids=["guessed", "given"])
def test_check_reads_raw_mocap_through_a_map(map_args):
    code, out, err = run("check", str(MOCAP / "cmu_16_15_walk_daz43.bvh"), *map_args, "--json")
    assert code in (0, 1), err  # a verdict, not "lacks rig joints"
    assert "retargeted onto humanoid with map daz" in err and "feet not locked" in err
    rep = strict(out)
    assert rep["frames"] > 400 and rep["fps"] == pytest.approx(120, rel=1e-5)


def test_check_of_an_unknown_map_is_one_line(tmp_path):
    code, out, err = run("generate", "-o", str(tmp_path / "c"), "--duration", "0.3", "-q")
    r = animtool("check", str(tmp_path / "c.bvh"), "--map", "nosuchmap")
    assert_one_line_error(r, "nosuchmap")


# ----------------------------------------------------------------------------- 8: one measure of the contacts
@pytest.mark.slow
@pytest.mark.skipif(not (MOCAP / "cmu_07_03_walk_daz43.bvh").exists(), reason="no mocap clips")
def test_retarget_reports_the_contacts_check_measures(tmp_path):
    out = tmp_path / "r.bvh"
    r = animtool("retarget", str(MOCAP / "cmu_07_03_walk_daz43.bvh"), "-o", str(out), "--json", timeout=600)
    assert r.returncode == 0, r.stderr
    mine = strict(r.stdout)["diagnostics"]
    c = animtool("check", str(out), "--json", timeout=600)
    ck = strict(c.stdout)["summary"]
    assert mine["slide_max_m"] == pytest.approx(ck["foot_slide_max_m"], abs=5e-5)
    assert mine["penetration_max_m"] == pytest.approx(ck["penetration_max_m"], abs=5e-5)
    # (the file's angles are rounded: a frame on the tolerance's edge may flip, as on 05_01: 553 and 554)
    assert abs(mine["check"]["zmp_outside_frames"] - ck["zmp_outside_frames"]) <= 1
    assert f"foot slide {ck['foot_slide_max_m'] * 1000:.2f} mm" in r.stderr


# ----------------------------------------------------------------------------- 9: the check in generate
def test_generate_carries_checks_verdict_and_strict_exits_1_when_not_clean(tmp_path):
    """A preset that lets the floor supply a friction ratio of 1.5 (beyond what check
    deems plausible, 0.8) against a 900 N shove with no step: the generator uses it, its
    own check rejects it. The report's ``check`` is what ``animtool check`` says of the
    written clip; ``--strict`` exits 1 (still writing, the report saying why)."""
    args = ("generate", "--push", "push-behind-120Ns", "--set", "step.enabled=false", "--set", "balance.friction=1.5",
            "--set", "push.force_N=900", "--duration", "0.8")
    code, out, err = run(*args, "-o", str(tmp_path / "c"), "--json")
    assert code == 0, err
    rep = strict(out)
    assert rep["check"]["clean"] is False and any("friction" in v for v in rep["check"]["violations"])
    assert "animtool: warning: the clip fails 'animtool check'" in err
    c = animtool("check", str(tmp_path / "c.bvh"), "--json")
    ck = strict(c.stdout)
    assert c.returncode == 1
    assert rep["check"]["clean"] == ck["clean"] and rep["check"]["violations"] == ck["violations"]
    code2, out2, err2 = run(*args, "-o", str(tmp_path / "d"), "--strict")
    assert code2 == 1 and "animtool: error: the clip fails 'animtool check'" in err2
    assert (tmp_path / "d.json").exists() and strict((tmp_path / "d.json").read_text())["check"]["clean"] is False
    # a clean clip passes --strict
    code3, _, err3 = run("generate", "--duration", "0.4", "-o", str(tmp_path / "e"), "--strict")
    assert code3 == 0 and "check: clean" in err3


# ----------------------------------------------------------------------------- 12: small ones
@pytest.mark.parametrize("args", [(), ("presets",), ("rigs",), ("maps",)])
def test_bare_group_prints_its_help_and_exits_0(args):
    r = animtool(*args)
    assert r.returncode == 0, r.stderr
    assert r.stdout.startswith("Usage: animtool") and "Commands:" in r.stdout
    assert r.stderr == ""


def _bvh_with_joints(path: Path, n: int) -> None:
    """A BVH whose root has ``n`` child joints named J0..J(n-1) (no rig joint but Hips)."""
    body = "".join(f"  JOINT J{i}\n  {{\n    OFFSET 0 1 0\n    CHANNELS 3 Zrotation Xrotation Yrotation\n"
                   f"    End Site\n    {{\n      OFFSET 0 1 0\n    }}\n  }}\n" for i in range(n))
    path.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 6 Xposition Yposition Zposition Zrotation "
                    f"Xrotation Yrotation\n{body}}}\nMOTION\nFrames: 2\nFrame Time: 0.0333333333\n"
                    + ("0 90 0 0 0 0" + " 0 0 0" * n + "\n") * 2)


def test_check_on_a_huge_joint_list_cuts_the_names(tmp_path):
    p = tmp_path / "many.bvh"
    _bvh_with_joints(p, 3000)
    r = animtool("check", str(p))
    assert_one_line_error(r, "J58, ... (2941 more)")  # Hips and J0..J58: 60 names
    assert len(r.stderr) < 2000
    assert "J59," not in r.stderr


def test_a_bvh_with_hips_but_no_legs_names_the_legs(tmp_path):
    p = tmp_path / "hips.bvh"
    _bvh_with_joints(p, 2)
    r = animtool("check", str(p))
    assert_one_line_error(r, "no joint found for LeftUpLeg, LeftLeg, LeftFoot, RightUpLeg, RightLeg, RightFoot")
    assert "no joint found for Hips" not in r.stderr


def test_pose_frame_and_jobs_zero_are_documented():
    r = animtool("generate", "--help")
    assert "-1 the last frame" in " ".join(r.stdout.split())
    r = animtool("batch", "--help")
    assert "'auto' or 0: one per CPU" in " ".join(r.stdout.split())


def test_verbose_levels_print_more(tmp_path):
    args = ("generate", "--duration", "0.3", "--force")
    r0 = animtool(*args, "-o", str(tmp_path / "a"))
    r1 = animtool(*args, "-o", str(tmp_path / "b"), "-v")
    r2 = animtool("-vv", *args, "-o", str(tmp_path / "c"))
    for r in (r0, r1, r2):
        assert r.returncode == 0, r.stderr
    assert "animtool: info:" not in r0.stderr
    assert "animtool: info: generator:" in r1.stderr and "animtool: debug:" not in r1.stderr
    assert "animtool: debug: resolved settings:" in r2.stderr
    assert len(r0.stderr) < len(r1.stderr) < len(r2.stderr)


def test_existing_outputs_say_exist_in_the_plural(tmp_path):
    r = animtool("generate", "--duration", "0.3", "-o", str(tmp_path / "a"), "-q")
    assert r.returncode == 0, r.stderr
    r = animtool("generate", "--duration", "0.3", "-o", str(tmp_path / "a"))
    assert_one_line_error(r, "a.json exist; use --force")
    r = animtool("generate", "--duration", "0.3", "-o", str(tmp_path / "a.bvh"))
    assert_one_line_error(r, "a.bvh, ", " exist; use --force")
    (tmp_path / "a.json").unlink()
    (tmp_path / "a.usda").unlink()
    r = animtool("generate", "--duration", "0.3", "-o", str(tmp_path / "a.bvh"))
    assert_one_line_error(r, "a.bvh exists; use --force")


def test_a_pose_from_a_bvh_without_the_rig_joints_cuts_the_names(tmp_path):
    p = tmp_path / "many.bvh"
    _bvh_with_joints(p, 500)
    r = animtool("generate", "--pose", f"{p}:0", "-o", str(tmp_path / "c"))
    assert_one_line_error(r, "lacks rig 'humanoid' joint(s)", "more)")
    assert len(r.stderr) < 2000
