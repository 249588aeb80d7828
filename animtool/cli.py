"""The ``animtool`` command line.

Data (``--json`` reports) goes to stdout, messages and progress to stderr. Exit codes:
0 success, 1 a result with violations (``check``) or a failed batch job, 2 bad input
(one line on stderr, never a traceback), 130 interrupted.
"""

from __future__ import annotations

import json
import math
import os
import sys
from pathlib import Path

import click

from . import __version__
from .errors import AnimtoolError, OutputError, caused_by_interrupt

CONTEXT = {"help_option_names": ["-h", "--help"], "max_content_width": 100}


class _State:
    verbose = 0
    quiet = False


STATE = _State()


def _use_color() -> bool:
    return "NO_COLOR" not in os.environ and sys.stderr.isatty()


def info(msg: str) -> None:
    """A message for people, on stderr (suppressed by -q)."""
    if not STATE.quiet:
        click.echo(msg, err=True, color=_use_color())


def emit_json(obj) -> None:
    click.echo(json.dumps(obj, indent=2, sort_keys=False, default=_json_default))


def _json_default(o):
    import numpy as np

    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.floating, np.integer)):
        return o.item()
    return str(o)


class AnimtoolGroup(click.Group):
    """Turns every user error into one line on stderr and its exit code."""

    def main(self, *args, **kwargs):
        kwargs["standalone_mode"] = False
        kwargs.setdefault("prog_name", "animtool")
        try:
            rv = super().main(*args, **kwargs)
            sys.exit(rv if isinstance(rv, int) else 0)
        except click.exceptions.Exit as e:
            sys.exit(e.exit_code)
        except click.exceptions.Abort:
            click.echo("animtool: interrupted", err=True)
            sys.exit(130)
        except KeyboardInterrupt:
            click.echo("animtool: interrupted (no partial outputs were left)", err=True)
            sys.exit(130)
        except click.UsageError as e:
            hint = f" (see 'animtool {e.ctx.command_path.split(' ', 1)[1]} --help')" if e.ctx and " " in e.ctx.command_path else " (see 'animtool --help')"
            click.echo(f"animtool: error: {e.format_message()}{hint}", err=True)
            sys.exit(2)
        except click.ClickException as e:
            click.echo(f"animtool: error: {e.format_message()}", err=True)
            sys.exit(e.exit_code)
        except AnimtoolError as e:
            click.echo(f"animtool: error: {e}", err=True)
            sys.exit(e.exit_code)
        except BrokenPipeError:
            sys.exit(1)
        except Exception as e:  # noqa: BLE001 - last resort, still one line
            if caused_by_interrupt(e):  # Ctrl-C inside a C extension surfaces as SystemError
                click.echo("animtool: interrupted (no partial outputs were left)", err=True)
                sys.exit(130)
            if STATE.verbose:
                raise
            click.echo(f"animtool: internal error: {type(e).__name__}: {e} (run with -v for details)", err=True)
            sys.exit(3)


@click.group(cls=AnimtoolGroup, context_settings=CONTEXT)
@click.version_option(__version__, "--version", prog_name="animtool")
@click.option("-v", "--verbose", count=True, help="More messages (twice: tracebacks on internal errors).")
@click.option("-q", "--quiet", is_flag=True, help="Only errors on stderr.")
def main(verbose: int, quiet: bool) -> None:
    """Physically plausible push reactions for human characters, as BVH and USD clips.

    \b
    Examples:
      animtool generate                      # default rig, standing, 30 Ns from behind
      animtool generate --push push-front-30Ns -o out/front
      animtool generate --set force_N=350 --set clip.duration_s=2 --json
      animtool check out/push-behind-30Ns.bvh
      animtool threshold --from front
      animtool batch 'push-*' --jobs 2 -o out/batch
      animtool preview out/push-behind-30Ns.bvh
      animtool retarget walk.bvh -o out/walk_on_rig.bvh
      animtool presets list
    """
    STATE.verbose = verbose
    STATE.quiet = quiet


# --------------------------------------------------------------------------- helpers


def verbosity(f):
    """-q/-v on a subcommand too (``animtool generate -q`` as well as ``animtool -q generate``)."""

    def set_quiet(ctx, param, value):
        if value:
            STATE.quiet = True
        return value

    def set_verbose(ctx, param, value):
        STATE.verbose += value or 0
        return value

    f = click.option("-q", "--quiet", "quiet_", is_flag=True, expose_value=False, callback=set_quiet,
                     help="Only errors on stderr.")(f)
    f = click.option("-v", "--verbose", "verbose_", count=True, expose_value=False, callback=set_verbose,
                     help="More messages.")(f)
    return f


def _progress(label: str):
    """A progress callback drawing a bar on stderr when it is a terminal."""
    if STATE.quiet or not sys.stderr.isatty():
        return None, (lambda: None)
    bars = [click.progressbar(length=1000, label=label, file=sys.stderr)]
    bars[0].__enter__()
    last = [0]

    def update(frac: float) -> None:
        n = int(frac * 1000)
        if n < last[0] - 100:  # a new run from the start: the preset's next strategy
            bars[0].__exit__(None, None, None)
            bars[0] = click.progressbar(length=1000, label=f"{label} (next strategy)", file=sys.stderr)
            bars[0].__enter__()
            last[0] = 0
        if n > last[0]:
            bars[0].update(n - last[0])
            last[0] = n

    def close() -> None:
        bars[0].__exit__(None, None, None)

    return update, close


def _output_targets(out: str | None, default_stem: str) -> tuple[list[tuple[object, Path]], Path]:
    """(exporter, path) pairs and the report path for ``-o``: a stem writes every
    registered format, a file with a known extension only that one."""
    from exporters import available_exporters, exporter_for_suffix

    p = Path(out) if out else Path("out") / default_stem
    suffix = p.suffix.lower()
    if suffix and not suffix[1:].isalpha():
        suffix = ""  # "push.v2", "x0.01": a dot inside a stem, not a file type
    if suffix and suffix != ".json":
        exp = exporter_for_suffix(suffix)
        return [(exp, p)], p.with_suffix(".json")
    stem = p.with_suffix("") if suffix == ".json" else p
    targets = []
    for exp in available_exporters().values():
        targets.append((exp, stem.with_name(stem.name + exp.extensions[0])))
    return targets, stem.with_name(stem.name + ".json")


def _prepare_dir(path: Path) -> None:
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create folder {str(path.parent)!r}: {e.strerror}") from None
    if not os.access(path.parent, os.W_OK):
        raise OutputError(f"folder {str(path.parent)!r} is not writable")


def _names_for(exporter, names: dict[str, str] | None) -> dict[str, str] | None:
    """BVH joint names must be identifiers (Blender and bvhio break on others): ``:`` and
    other characters become ``_`` there (``mixamorig:Hips`` -> ``mixamorig_Hips``, as
    Blender names them); USD keeps the originals in ``jointNames``."""
    import re

    if names is None or getattr(exporter, "name", "") != "bvh":
        return names
    out = {}
    for k, v in names.items():
        t = re.sub(r"[^A-Za-z0-9_]", "_", v)
        out[k] = t if re.match(r"[A-Za-z_]", t) else "_" + t
    return out


def resolve_pose(rig, pose: str):
    """``--pose``: a pose name, a pose YAML, or ``FILE.bvh:FRAME``."""
    from .poses import resolve_pose_arg

    return resolve_pose_arg(rig, pose)


# --------------------------------------------------------------------------- generate


@main.command(context_settings=CONTEXT)
@click.option("--rig", "rig_name", default="humanoid", show_default=True, help="Rig name in rigs/ or a YAML path.")
@click.option("--height", type=float, default=None, help="Body height [m] (rescales the rig).")
@click.option("--mass", type=float, default=None, help="Body mass [kg] (rescales the rig).")
@click.option("--pose", default="standing", show_default=True,
              help="Start pose: a name from the rig, a pose YAML, or FILE.bvh:FRAME.")
@click.option("--push", "push_name", default="push-behind-30Ns", show_default=True,
              help="Push preset name in presets/ or a YAML path.")
@click.option("-o", "--out", default=None,
              help="Output stem (all formats) or file (that format), plus a .json report. "
                   "Default: out/<preset>.")
@click.option("--fps", type=float, default=None, help="Clip frame rate [1/s] (default: the preset's).")
@click.option("--duration", type=float, default=None, help="Clip length [s] (default: the preset's).")
@click.option("--solver", type=click.Choice(["qpoases", "daqp", "ipopt", "osqp"]), default=None,
              help="QP solver (default: the preset's, daqp).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE",
              help="Override a preset value, e.g. push.force_N=250 (repeatable).")
@click.option("--json", "as_json", is_flag=True, help="Print the report as JSON on stdout.")
@click.option("--force", is_flag=True, help="Overwrite existing outputs.")
@click.option("--names", "names_scheme", default=None, metavar="SCHEME|MAP.yaml",
              help="Joint names of the outputs: humanik, mixamo, unreal, smpl, daz, cmu_asf or a map YAML "
                   "(default: the rig's own, HumanIK style).")
@click.option("--preview", "preview_png", is_flag=True,
              help="Also draw <out>.png: filmstrips, CoM and ZMP plots (needs animtool[plots]).")
@click.option("--clip", "walk_clip", default=None, metavar="WALK.bvh",
              help="Push during this captured walk (retargeted onto the rig): the walk up to the push, the "
                   "reaction after it. Push directions are relative to the walker's heading.")
@click.option("--map", "walk_map", default=None, metavar="NAME|MAP.yaml",
              help="Name map for --clip (default: guessed).")
@click.option("--at", "at_s", type=float, default=None, metavar="SECONDS",
              help="With --clip: when the push starts [s] (default: the preset's push.start_s).")
@verbosity
def generate(rig_name, height, mass, pose, push_name, out, fps, duration, solver, overrides, as_json, force,
             names_scheme, preview_png, walk_clip, walk_map, at_s):
    """Generate a push reaction and export it (BVH, plus every registered format).

    \b
    Examples:
      animtool generate
      animtool generate --push push-behind-120Ns -o out/big.bvh
      animtool generate --height 1.80 --mass 80 --set force_N=320
      animtool generate --clip walk.bvh --push walk-push-behind-120Ns --at 1.2
    """
    from .clip import atomic_write_text
    from .generate import generate as run
    from .presets import load_preset
    from .rig import load_rig

    for name, val, lo, hi in (("--fps", fps, 1, 1000), ("--duration", duration, 1e-3, 60)):
        if val is not None and not (lo <= val <= hi):
            raise click.BadParameter(f"must be in [{lo:g}, {hi:g}], got {val:g}", param_hint=name)
    if (walk_map is not None or at_s is not None) and walk_clip is None:
        raise click.BadParameter("--map and --at go with --clip WALK.bvh", param_hint="--clip")
    preset = load_preset(push_name, overrides)
    rig = load_rig(rig_name, height_m=height, mass_kg=mass)
    walk = None
    if walk_clip is not None:
        from .walking import load_walk

        walk = load_walk(rig, walk_clip, map_name=walk_map, fps=fps or preset.clip.fps)
        q0 = None
    else:
        q0 = resolve_pose(rig, pose)
    names = None
    if names_scheme:
        from .retarget import load_map, output_names

        names = output_names(load_map(names_scheme, rig), rig)
    targets, report_path = _output_targets(out, preset.name)
    preview_path = report_path.with_suffix(".png") if preview_png else None
    if preview_path is not None:
        from .preview import check_available

        check_available()
    all_paths = [p for _, p in targets] + ([preview_path] if preview_path else []) + [report_path]
    if not force:
        existing = [str(p) for p in all_paths if p.exists()]
        if existing:
            raise OutputError(f"{', '.join(existing)} exists; use --force to overwrite")
    for p in all_paths:
        _prepare_dir(p)
    from .batch import interrupts_that_stick

    update, close = _progress("balancing")
    try:
        with interrupts_that_stick():  # CasADi swallows a Ctrl-C that lands inside a QP solve
            if walk is not None:
                from .walking import generate_from_walk

                result = generate_from_walk(rig, preset, walk, at_s=at_s, solver=solver, duration_s=duration,
                                            progress=update, source=str(walk_clip))
            else:
                result = run(rig, preset, q0, solver=solver, duration_s=duration, fps=fps, progress=update,
                             pose_name=pose)
    finally:
        close()
    result.clip.name = report_path.stem
    png = None
    if preview_path is not None:
        from .preview import preview_data_from_clip, render_png_bytes

        png, _ = render_png_bytes(preview_data_from_clip(result.clip, result.report()))
    report = result.report()
    report["outputs"] = [str(p) for p in all_paths]
    report["rig"] = rig.name
    report["output_names"] = names
    from .batch import signals_deferred
    from .clip import atomic_write_bytes

    with signals_deferred():  # Ctrl-C waits until every output is written (ms), so none is missing
        for exp, path in targets:
            exp.write(result.clip, path, names=_names_for(exp, names))
        if png is not None:
            atomic_write_bytes(preview_path, png)
        atomic_write_text(report_path, json.dumps(report, indent=2, default=_json_default) + "\n")
    m = report["metrics"]
    info(f"{report['outcome']}: {preset.name} ({report['impulse_Ns']:.1f} Ns) on {rig.name}, "
         f"{report['frames']} frames at {report['fps']:g} fps"
         + (f"; planted balance failed at {report['switch_time_s']:.3f} s ({report['switch_reason']})"
            if report["switch_time_s"] is not None else "")
         + f"; ZMP margin min {m['zmp_margin_min_m'] * 1000:.1f} mm, CoM drop {m['com_drop_max_m'] * 100:.1f} cm")
    for st in report.get("steps") or []:
        if st.get("touchdown_s") is not None:
            lr = st.get("leg_ratio")
            if st.get("landing_rule") == "capture":
                how = (f"capture-point step, the capture point {st['capture_point_in_sole_m'] * 100:.1f} cm "
                       "inside the landed sole" if st.get("capture_point_in_sole_m", 0.0) >= 0.0 else
                       f"capture-point step, the capture point {-st['capture_point_in_sole_m'] * 100:.1f} cm "
                       "outside the landed sole")
            else:
                how = "leg ratio " + (f"{lr:.2f}" if lr is not None else "- (no tilt towards the step at touchdown)")
            info(f"  step: {st['foot']} lifted at {st['liftoff_s']:.3f} s, landed at {st['touchdown_s']:.3f} s at "
                 f"({st['landing_position_m'][0]:.2f}, {st['landing_position_m'][1]:.2f}) m, {how}"
                 + (f" [{st['tolerance_note']}]" if st.get("tolerance_note") else ""))
        elif st.get("liftoff_s") is not None:
            info(f"  step: {st['foot']} lifted at {st['liftoff_s']:.3f} s, no touchdown")
    w = report.get("walk")
    if w is not None:
        info(f"  walk: pushed at {w['takeover_s']:.3f} s (frame {w['takeover_frame']}, "
             f"{'double' if len(w['feet_down']) > 1 else 'single'} support on {', '.join(w['feet_down'])}), "
             f"walking {w['walk_speed_mps']:.2f} m/s"
             + (f"; {w['stepping_foot']} step {w['pushed_step_length_m']:.2f} m (unperturbed "
                f"{w['unperturbed_step_length_m']:.2f} m)" if w.get("pushed_step_length_m") is not None
                and w.get("unperturbed_step_length_m") is not None else ""))
    sg = report.get("strategy")
    if sg is not None and len(sg["tried"]) > 1:
        def _said(e):
            return "fell" if e["outcome"] == "fell" else f"{e['final_com_speed_mps'] * 100:.1f} cm/s at the end"

        info(f"  strategy: {sg['used']} (tried " + "; ".join(f"{e['strategy']}: {_said(e)}" for e in sg["tried"]) + ")")
    if report["outcome"] == "fell":
        info(f"  FELL at {report['fall_time_s']:.3f} s: {report['fall_reason']}; the clip ends there")
    elif report["outcome"] == "stepping":
        info("  the clip ended during the step (make it longer with --duration)")
    for p in all_paths:
        info(f"wrote {p}")
    if as_json:
        emit_json(report)


# --------------------------------------------------------------------------- check


@main.command(context_settings=CONTEXT)
@click.argument("clip", type=click.Path(dir_okay=False))
@click.option("--rig", "rig_name", default=None, help="Rig (default: from the report beside the clip, else humanoid).")
@click.option("--push", "push_name", default=None,
              help="Push preset the clip was made with (default: from the report beside the clip, else none).")
@click.option("--cutoff-hz", type=float, default=None,
              help="Low-pass before differentiating [Hz] (default: 8 Hz above 60 fps, none otherwise).")
@click.option("--method", type=click.Choice(["momentum", "rnea"]), default="momentum", show_default=True,
              help="Ground wrench from differences of the centroidal momentum, or RNEA at each frame.")
@click.option("--from", "from_s", type=float, default=None,
              help="Judge the frames from this time on [s] (default: a walk-push clip from its takeover, as its "
                   "report says: the frames before it are the captured walk; else the whole clip).")
@click.option("--json", "as_json", is_flag=True, help="Print the audit as JSON (with per-frame tracks) on stdout.")
@verbosity
def check(clip, rig_name, push_name, cutoff_hz, method, from_s, as_json):
    """Audit the physics of a BVH clip (ours or hand-keyed), independently of the solver.

    Inverse dynamics on finite differences of the clip give the ground wrench; the ZMP
    must lie in the support of the feet in contact, feet must not slide or sink, joints
    stay in range, friction stays plausible. Exit 0 clean, 1 violations, 2 bad input.

    \b
    Examples:
      animtool check out/push-behind-30Ns.bvh
      animtool check hand_keyed.bvh --push push-behind-30Ns --json
      animtool check out/walk-push.bvh --from 0     (the captured walk too)
    """
    from .audit import audit_clip, push_from_report
    from .bvh import read_bvh, rig_q_from_bvh
    from .errors import InputError
    from .presets import load_preset, resolve_push
    from .rig import load_rig

    path = Path(clip)
    if not path.exists():
        raise InputError("file not found", path=str(path))
    report = None
    rep_path = path.with_suffix(".json")
    if rep_path.exists():
        try:
            report = json.loads(rep_path.read_text())
        except (OSError, ValueError) as e:
            raise InputError(f"cannot read the report beside the clip: {e}", path=str(rep_path)) from None
    rig_info = (report or {}).get("settings", {}).get("rig", {}) if report else {}
    rig = load_rig(rig_name or rig_info.get("name", "humanoid"),
                   height_m=None if rig_name else rig_info.get("height_m"),
                   mass_kg=None if rig_name else rig_info.get("mass_kg"))
    motion = read_bvh(path)
    names = (report or {}).get("output_names") or None
    Q = rig_q_from_bvh(rig, motion, names=_names_for(type("bvh", (), {"name": "bvh"})(), names))
    if push_name:
        push = resolve_push(load_preset(push_name), rig, Q[0])
    else:
        push = push_from_report(report) if report else None
    if cutoff_hz is not None and cutoff_hz < 0:
        raise click.BadParameter("must be >= 0", param_hint="--cutoff-hz")
    where = ""
    last_s = (len(Q) - 2) / motion.fps  # the last frame with a central difference
    if from_s is None and report and isinstance(report.get("walk"), dict):
        from_s = float(report["walk"].get("takeover_s", 0.0))
        where = " (the walk before it is the captured motion; --from 0 judges it too)"
        if from_s >= last_s:
            raise InputError(f"the clip ends {max(0.0, (len(Q) - 1) / motion.fps - from_s):.3f} s after the walk's "
                             f"takeover at {from_s:.3f} s: no generated frames to judge (--from 0 judges the "
                             f"captured walk)", path=str(path))
    frame_range = None
    if from_s is not None:
        if not (math.isfinite(from_s) and 0.0 <= from_s < last_s):
            raise click.BadParameter(f"must be in [0, {last_s:.3f}) s (the clip's length), "
                                     f"got {from_s:g}", param_hint="--from")
        i0 = int(round(from_s * motion.fps))
        frame_range = (i0 + 1, len(Q) - 1)
    res = audit_clip(rig, Q, motion.fps, push, cutoff_hz=cutoff_hz, method=method, frame_range=frame_range)
    s = res.summary
    info(("clean" if res.clean else "VIOLATIONS") + f": {path} ({res.frames} frames at {res.fps:g} fps, push "
         + (f"{push.impulse_Ns:.1f} Ns on {push.body}" if push else "none") + ")")
    if frame_range is not None:
        info(f"  judged from {from_s:.3f} s (frame {frame_range[0] - 1}){where}")
    info(f"  ZMP margin min {s['zmp_margin_min_m'] * 1000:.1f} mm, foot slide {s['foot_slide_max_m'] * 1000:.2f} mm, "
         f"penetration {s['penetration_max_m'] * 1000:.2f} mm, friction {s['friction_ratio_max']:.2f}, "
         f"CoM drop {s['com_drop_max_m'] * 100:.1f} cm, final CoM speed {s['final_com_speed_mps'] * 100:.1f} cm/s")
    for v in res.violations:
        info(f"  - {v}")
    if as_json:
        out = res.as_dict()
        out["clip"] = str(path)
        out["push"] = ({"impulse_Ns": push.impulse_Ns, "body": push.body, "force_vector_N": list(push.force_vector_N),
                        "start_s": push.start_s, "duration_s": push.duration_s} if push else None)
        emit_json(out)
    return 0 if res.clean else 1


# --------------------------------------------------------------------------- threshold


@main.command(context_settings=CONTEXT)
@click.option("--from", "from_", type=click.Choice(["behind", "front", "left", "right"]), default="behind",
              show_default=True, help="Where the pusher stands.")
@click.option("--duration", type=float, default=0.1, show_default=True, help="Push duration [s].")
@click.option("--rig", "rig_name", default="humanoid", show_default=True, help="Rig name or YAML path.")
@click.option("--height", type=float, default=None, help="Body height [m].")
@click.option("--mass", type=float, default=None, help="Body mass [kg].")
@click.option("--pose", default="standing", show_default=True, help="Start pose.")
@click.option("--push", "push_name", default="push-behind-30Ns", show_default=True,
              help="Preset giving everything but force and direction (point, clip, balance).")
@click.option("--set", "overrides", multiple=True, metavar="KEY=VALUE", help="Override a preset value.")
@click.option("--tol", type=float, default=0.5, show_default=True, help="Bisection tolerance [Ns].")
@click.option("--solver", type=click.Choice(["qpoases", "daqp", "ipopt", "osqp"]), default=None, help="QP solver.")
@click.option("--json", "as_json", is_flag=True, help="Print the result as JSON on stdout.")
@verbosity
def threshold(from_, duration, rig_name, height, mass, pose, push_name, overrides, tol, solver, as_json):
    """Find the largest impulse held without a step (the paper's fig. 11), by bisection.

    \b
    Examples:
      animtool threshold --from behind
      animtool threshold --from front --duration 0.2 --json
    """
    from .presets import load_preset
    from .rig import load_rig
    from .threshold import find_threshold

    if not 0.01 <= duration <= 2.0:
        raise click.BadParameter(f"must be in [0.01, 2] s, got {duration:g}", param_hint="--duration")
    if not 0.01 <= tol <= 20:
        raise click.BadParameter(f"must be in [0.01, 20] Ns, got {tol:g}", param_hint="--tol")
    preset = load_preset(push_name, list(overrides) + [f"push.from={from_}", "push.force_N=100",
                                                       f"push.duration_s={duration}"])
    rig = load_rig(rig_name, height_m=height, mass_kg=mass)
    q0 = resolve_pose(rig, pose)

    def show(t):
        if STATE.verbose or sys.stderr.isatty():
            info(f"  {t['impulse_Ns']:6.2f} Ns: {t['outcome']}" + (f" at {t['switch_time_s']:.3f} s ({t['reason']})"
                                                                  if t["switch_time_s"] is not None else ""))

    res = find_threshold(rig, q0, from_=from_, duration_s=duration, preset=preset, tol_Ns=tol, solver=solver,
                         progress=show)
    info(f"from {from_}, {duration:g} s pushes: held {res.held_Ns:.2f} Ns, stepped at {res.failed_Ns:.2f} Ns "
         f"-> threshold {res.threshold_Ns:.2f} Ns ({len(res.trials)} runs)")
    if as_json:
        emit_json(res.as_dict())


# --------------------------------------------------------------------------- listings


@main.group(context_settings=CONTEXT)
def presets():
    """Shipped push presets."""


@presets.command("list")
@click.option("--json", "as_json", is_flag=True, help="JSON on stdout.")
def presets_list(as_json):
    """List the shipped presets with one-line descriptions."""
    from .presets import list_presets

    _listing(list_presets(), as_json)


@main.group(context_settings=CONTEXT)
def rigs():
    """Shipped rigs."""


@rigs.command("list")
@click.option("--json", "as_json", is_flag=True, help="JSON on stdout.")
def rigs_list(as_json):
    """List the shipped rigs with one-line descriptions."""
    from .rig import list_rigs

    _listing(list_rigs(), as_json)


def _listing(rows: list[tuple[str, str]], as_json: bool) -> None:
    """(name, description) rows as an aligned table or JSON, on stdout."""
    if as_json:
        emit_json([{"name": n, "description": d} for n, d in rows])
    else:
        w = max((len(n) for n, _ in rows), default=0)
        for n, d in rows:
            click.echo(f"{n:<{w}}  {d}")


from .commands_batch import register as _register_batch; _register_batch(main)  # noqa: E402,E702 - batch, preview
from .commands_retarget import register as _register_retarget; _register_retarget(main)  # noqa: E402,E702

if __name__ == "__main__":  # pragma: no cover
    main()
