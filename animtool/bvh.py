"""Reading BVH files, and mapping BVH motion back onto a rig.

:func:`read_bvh` (or :func:`parse_bvh` for text) returns a :class:`BvhMotion`: the joint
hierarchy (offsets and channels exactly as in the file, in file units, usually cm) and
the motion rows. The reader copes with what real files do: per-joint channel orders
(mixed within one file), 0 to 6 channels per joint (position channels on any joint),
End Sites, ``{`` on the ROOT/JOINT line or on its own, tabs, CRLF or CR line ends,
scientific notation. Anything malformed raises :class:`animtool.errors.BvhError` naming
the file and the 1-based line.

Conventions (see :mod:`animtool.conventions`): a joint's rotation channels, in the order
listed, multiply as ``R = R0 @ R1 @ R2`` (column vectors), angles in degrees in the file.
A position channel replaces that component of the joint's OFFSET (the usual reading, as
Blender and bvhio do), so a root with ``OFFSET 0 0 0`` and position channels is placed at
the channel values. BVH axes are whatever the file uses (Y up for mocap and for
:class:`exporters.bvh.BvhExporter`).

:func:`angles_for_axes` / :func:`angle_tracks_for_axes` recover hinge angles for a rig
joint's axis list (Tait-Bryan, proper Euler, signed axes, 1-axis hinges) from rotation
matrices, choosing the solution branch nearest the previous frame.
:func:`rig_q_from_bvh` turns a BVH written for a rig (joint names = segment names, rest
pose = the rig's T-pose) back into Pinocchio configurations.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Sequence

import numpy as np

from .conventions import axis_rotation, rot_from_bvh, vec_from_bvh_cm
from .errors import BvhError, short_list

__all__ = [
    "BvhJoint",
    "BvhMotion",
    "CHANNEL_NAMES",
    "read_bvh",
    "parse_bvh",
    "angles_for_axes",
    "angle_tracks_for_axes",
    "matrix_to_quat_xyzw",
    "rig_q_from_bvh",
]

CHANNEL_NAMES: tuple[str, ...] = ("Xposition", "Yposition", "Zposition", "Xrotation", "Yrotation", "Zrotation")
"""The six BVH channel names (matched case-insensitively, stored in this spelling)."""

_CHANNEL_BY_LOWER = {c.lower(): c for c in CHANNEL_NAMES}
_AXIS_INDEX = {"x": 0, "y": 1, "z": 2}
_AXIS_NAMES = "xyz"

_NUM = r"[+-]?(?:\d+(?:\.\d*)?|\.\d+)(?:[eE][+-]?\d+)?"
_NUM_RE = re.compile(_NUM)
_ROW_RE = re.compile(rf"\s*(?:{_NUM}(?:\s+{_NUM})*)?\s*")
_TOKEN_RE = re.compile(r"[{}]|[^\s{}]+")
_FRAMES_RE = re.compile(r"\s*frames\s*:?\s*(\S*)\s*(.*)", re.IGNORECASE)
_FRAME_TIME_RE = re.compile(r"\s*frame\s*time\s*:?\s*(\S*)\s*(.*)", re.IGNORECASE)
_HIER_KEYWORDS = "OFFSET, CHANNELS, JOINT, End Site, { or }"

_TWO_PI = 2.0 * math.pi
_SINGULAR_EPS = 1e-12
"""Below this the middle Euler angle is treated as gimbal-locked (first angle kept)."""


# ---------------------------------------------------------------------------------------
# data


@dataclass(frozen=True, eq=False)
class BvhJoint:
    """One joint of a BVH hierarchy, as written in the file.

    Attributes:
        name: the joint name (tokens after ROOT/JOINT joined by one space).
        parent: index of the parent joint in :attr:`BvhMotion.joints`, -1 for the root.
        offset: (3,) OFFSET in file units (usually cm), in the parent's frame, BVH axes.
        channels: channel names in file order, e.g. ``("Zrotation", "Xrotation", "Yrotation")``.
        end_site: (3,) End Site OFFSET in file units, or None.
        line: 1-based line of the ROOT/JOINT keyword.
    """

    name: str
    parent: int
    offset: np.ndarray
    channels: tuple[str, ...]
    end_site: np.ndarray | None = None
    line: int = 0

    @property
    def rotation_order(self) -> str:
        """The rotation channels' axes in file order, e.g. ``"ZXY"`` (may be shorter than 3)."""
        return "".join(c[0] for c in self.channels if c.endswith("rotation"))


@dataclass(eq=False)
class BvhMotion:
    """A parsed BVH file.

    Attributes:
        joints: joints in file (depth-first, parent-first) order; ``joints[0]`` is the root.
        frame_time_s: the ``Frame Time`` [s].
        frames: (F, n_channels) motion rows as in the file: positions in file units,
            rotations in degrees.
        path: the file name used in error messages.
    """

    joints: list[BvhJoint]
    frame_time_s: float
    frames: np.ndarray
    path: str = "<string>"

    # ----- sizes and names -------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.frames.shape[0])

    @property
    def n_joints(self) -> int:
        return len(self.joints)

    @property
    def n_channels(self) -> int:
        return int(self.frames.shape[1])

    @property
    def fps(self) -> float:
        """Frames per second [1/s] (``1 / frame_time_s``)."""
        return 1.0 / self.frame_time_s

    @property
    def joint_names(self) -> list[str]:
        return [j.name for j in self.joints]

    def joint_index(self, name: str) -> int:
        """Index of the joint called ``name``; an unknown name lists the file's joints."""
        for i, j in enumerate(self.joints):
            if j.name == name:
                return i
        raise BvhError(f"no joint {name!r}; joints: {', '.join(self.joint_names)}", path=self.path)

    def children(self, joint_index: int) -> list[int]:
        """Indices of the direct children of a joint."""
        return [i for i, j in enumerate(self.joints) if j.parent == joint_index]

    @cached_property
    def _channel_starts(self) -> list[int]:
        starts, n = [], 0
        for j in self.joints:
            starts.append(n)
            n += len(j.channels)
        return starts

    def channel_slice(self, joint_index: int) -> slice:
        """Columns of :attr:`frames` holding this joint's channels."""
        s = self._channel_starts[joint_index]
        return slice(s, s + len(self.joints[joint_index].channels))

    def channel(self, joint_index: int, name: str) -> np.ndarray | None:
        """(F,) values of one channel of a joint (file units or degrees), None if absent."""
        j = self.joints[joint_index]
        if name not in j.channels:
            return None
        return self.frames[:, self._channel_starts[joint_index] + j.channels.index(name)]

    # ----- kinematics (file units, BVH axes) -------------------------------------------
    def local_rotations(self) -> np.ndarray:
        """(F, J, 3, 3) each joint's rotation relative to its parent, in BVH axes.

        Each joint's rotation channels are applied in that joint's own file order,
        ``R = R0 @ R1 @ R2``; a joint without rotation channels gets the identity.
        """
        F = self.n_frames
        out = np.empty((F, self.n_joints, 3, 3))
        for ji, j in enumerate(self.joints):
            R = np.broadcast_to(np.eye(3), (F, 3, 3))
            s = self._channel_starts[ji]
            for k, c in enumerate(j.channels):
                if c.endswith("rotation"):
                    R = R @ axis_rotation(c[0], np.radians(self.frames[:, s + k]))
            out[:, ji] = R
        return out

    def local_translations(self) -> np.ndarray:
        """(F, J, 3) each joint's origin in its parent's frame, file units.

        The OFFSET, with each component that has a position channel replaced by the
        channel's value.
        """
        F = self.n_frames
        out = np.empty((F, self.n_joints, 3))
        for ji, j in enumerate(self.joints):
            out[:, ji] = j.offset
            s = self._channel_starts[ji]
            for k, c in enumerate(j.channels):
                if c.endswith("position"):
                    out[:, ji, _AXIS_INDEX[c[0].lower()]] = self.frames[:, s + k]
        return out

    def root_positions(self) -> np.ndarray:
        """(F, 3) the root joint's position in file units, BVH axes."""
        return self.local_translations()[:, 0].copy()

    def world_transforms(self) -> tuple[np.ndarray, np.ndarray]:
        """Forward kinematics: world rotations (F, J, 3, 3) and positions (F, J, 3) [file units]."""
        R_loc = self.local_rotations()
        t_loc = self.local_translations()
        R = np.empty_like(R_loc)
        p = np.empty_like(t_loc)
        for ji, j in enumerate(self.joints):
            if j.parent < 0:
                R[:, ji] = R_loc[:, ji]
                p[:, ji] = t_loc[:, ji]
            else:
                Rp = R[:, j.parent]
                R[:, ji] = Rp @ R_loc[:, ji]
                p[:, ji] = p[:, j.parent] + np.einsum("fij,fj->fi", Rp, t_loc[:, ji])
        return R, p

    def world_positions(self) -> np.ndarray:
        """(F, J, 3) every joint's world position in file units, BVH axes."""
        return self.world_transforms()[1]

    def end_site_world_positions(self) -> dict[int, np.ndarray]:
        """World positions (F, 3) [file units] of the End Sites, by joint index."""
        R, p = self.world_transforms()
        return {ji: p[:, ji] + R[:, ji] @ j.end_site
                for ji, j in enumerate(self.joints) if j.end_site is not None}


# ---------------------------------------------------------------------------------------
# parsing


def read_bvh(path: str | os.PathLike[str]) -> BvhMotion:
    """Read a text BVH file. Raises :class:`BvhError` (with the path, and the line where
    there is one) for a missing, unreadable, binary, empty or malformed file."""
    name = str(path)
    try:
        data = Path(path).read_bytes()
    except FileNotFoundError:
        raise BvhError("no such file", path=name) from None
    except IsADirectoryError:
        raise BvhError("is a directory, not a BVH file", path=name) from None
    except PermissionError:
        raise BvhError("permission denied", path=name) from None
    except OSError as e:
        raise BvhError(f"cannot read: {e.strerror or e}", path=name) from None
    return parse_bvh(_decode(data, name), path=name)


def _decode(data: bytes, path: str) -> str:
    """Bytes -> text; binary data (control bytes other than whitespace) is an error."""
    data = data.rstrip(b"\x1a")  # a DOS end-of-file mark
    m = re.search(rb"[\x00-\x08\x0e-\x1f\x7f]", data)
    if m is not None:
        line = data.count(b"\n", 0, m.start()) + 1
        raise BvhError(f"binary data (byte 0x{data[m.start()]:02x}), not a text BVH file", path=path, line=line)
    if data.startswith(b"\xef\xbb\xbf"):
        data = data[3:]
    try:
        return data.decode("utf-8")
    except UnicodeDecodeError:
        return data.decode("latin-1")  # old tools write names in a legacy code page


def parse_bvh(text: str, path: str = "<string>") -> BvhMotion:
    """Parse BVH ``text``; ``path`` is only used in error messages."""
    return _Parser(text, path).parse()


@dataclass
class _Node:
    """A joint or End Site being parsed."""

    name: str
    line: int
    index: int  # joint index, or -1 for an End Site
    offset: np.ndarray | None = None
    channels: tuple[str, ...] | None = None


def _what(node: _Node) -> str:
    return "End Site" if node.index < 0 else f"joint {node.name!r}"


class _HierarchyBuilder:
    """The HIERARCHY section's statements, one at a time, into joints: the open braces as a
    stack, the joints by index with their parents, End Sites and names; every malformed
    statement raises the parser's one-line error at its line."""

    def __init__(self, parser):
        self.p = parser
        self.nodes: list[_Node] = []
        self.parents: list[int] = []
        self.end_sites: dict[int, np.ndarray] = {}
        self.names: dict[str, int] = {}
        self.stack: list[_Node] = []
        self.expect_brace: _Node | None = None
        self.root_done = False

    def statement(self, line: int, toks: list[str]) -> None:
        kw = toks[0]
        up = kw.upper()
        if self.expect_brace is not None:
            self._open(line, kw)
        elif kw == "{":
            raise self.p.err("unbalanced braces: '{' without ROOT, JOINT or End Site before it", line)
        elif kw == "}":
            self._close(line)
        elif self.root_done:
            self._after_root(line, toks)
        elif up in ("ROOT", "JOINT"):
            self._joint(line, toks)
        elif up == "END":
            self._end_site(line, toks)
        elif up == "OFFSET":
            self._offset(line, toks)
        elif up == "CHANNELS":
            self._channels(line, toks)
        elif up == "HIERARCHY":
            raise self.p.err("a second HIERARCHY", line)
        elif up in ("FRAMES:", "FRAMES", "FRAME"):
            raise self.p.err(f"missing MOTION before {' '.join(toks[:2])!r}", line)
        else:
            raise self.p.err(f"unknown keyword {kw!r} (expected {_HIER_KEYWORDS})", line)

    def _open(self, line: int, kw: str) -> None:
        node = self.expect_brace
        if kw != "{":
            raise self.p.err(f"expected '{{' after {_what(node)} (line {node.line}), found {kw!r}", line)
        self.stack.append(node)
        self.expect_brace = None

    def _close(self, line: int) -> None:
        if not self.stack:
            raise self.p.err("unbalanced braces: '}' without a matching '{'", line)
        node = self.stack.pop()
        if node.offset is None:
            raise self.p.err(f"{_what(node)} (line {node.line}) has no OFFSET", line)
        if node.index < 0:
            self.end_sites[self.stack[-1].index] = node.offset
        if not self.stack:
            self.root_done = True

    def _after_root(self, line: int, toks: list[str]) -> None:
        up = toks[0].upper()
        if up == "ROOT":
            raise self.p.err("a second ROOT: files with several roots are not supported", line)
        if up in ("FRAMES:", "FRAMES", "FRAME"):
            raise self.p.err(f"missing MOTION before {' '.join(toks[:2])!r}", line)
        raise self.p.err(f"unexpected {toks[0]!r} after the hierarchy (expected MOTION)", line)

    def _joint(self, line: int, toks: list[str]) -> None:
        kw, up, stack = toks[0], toks[0].upper(), self.stack
        if up == "ROOT" and (stack or self.nodes):
            raise self.p.err("ROOT inside the hierarchy (only the first joint is ROOT; use JOINT)", line)
        if up == "JOINT":
            if not stack:
                raise self.p.err("JOINT before ROOT", line)
            if stack[-1].index < 0:
                raise self.p.err("JOINT inside an End Site", line)
        if len(toks) < 2:
            raise self.p.err(f"{kw} without a name", line)
        name = " ".join(toks[1:])
        if name in self.names:
            first = self.nodes[self.names[name]].line
            raise self.p.err(f"duplicate joint name {name!r} (first at line {first})", line)
        node = _Node(name=name, line=line, index=len(self.nodes))
        self.names[name] = node.index
        self.parents.append(stack[-1].index if stack else -1)
        self.nodes.append(node)
        self.expect_brace = node

    def _end_site(self, line: int, toks: list[str]) -> None:
        stack = self.stack
        if len(toks) != 2 or toks[1].upper() != "SITE":
            raise self.p.err(f"expected 'End Site', found {' '.join(toks)!r}", line)
        if not stack:
            raise self.p.err("End Site before ROOT", line)
        if stack[-1].index < 0:
            raise self.p.err("End Site inside an End Site", line)
        if stack[-1].index in self.end_sites:
            raise self.p.err(f"joint {stack[-1].name!r} has a second End Site", line)
        self.expect_brace = _Node(name="End Site", line=line, index=-1)

    def _offset(self, line: int, toks: list[str]) -> None:
        if not self.stack:
            raise self.p.err("OFFSET outside any joint", line)
        node = self.stack[-1]
        if node.offset is not None:
            raise self.p.err("a second OFFSET in the same joint", line)
        if len(toks) != 4:
            raise self.p.err(f"OFFSET needs 3 numbers, got {len(toks) - 1}", line)
        node.offset = np.array([self.p.number(t, line, "OFFSET") for t in toks[1:]])

    def _channels(self, line: int, toks: list[str]) -> None:
        if not self.stack:
            raise self.p.err("CHANNELS outside any joint", line)
        node = self.stack[-1]
        if node.index < 0:
            raise self.p.err("CHANNELS inside an End Site", line)
        if node.channels is not None:
            raise self.p.err("a second CHANNELS in the same joint", line)
        node.channels = self.p.channels(toks, line)

    def joints(self, end: int) -> list[BvhJoint]:
        """The joints once every statement is read; ``end``: the line to blame for what is
        left open."""
        if self.expect_brace is not None:
            raise self.p.err(f"expected '{{' after {_what(self.expect_brace)} (line {self.expect_brace.line})", end)
        if self.stack:
            open_j = self.stack[-1]
            raise self.p.err(f"unbalanced braces: {_what(open_j)} opened at line {open_j.line} is not closed "
                             f"({len(self.stack)} '}}' missing)", end)
        if not self.nodes:
            raise self.p.err("no ROOT in the HIERARCHY", end)
        return [BvhJoint(name=n.name, parent=self.parents[i], offset=n.offset,  # type: ignore[arg-type]
                         channels=n.channels if n.channels is not None else (),
                         end_site=self.end_sites.get(i), line=n.line)
                for i, n in enumerate(self.nodes)]


class _Parser:
    def __init__(self, text: str, path: str):
        self.path = path
        text = text.lstrip("\ufeff").replace("\r\n", "\n").replace("\r", "\n")
        self.lines = text.split("\n")

    def err(self, message: str, line: int | None) -> BvhError:
        return BvhError(message, path=self.path, line=line)

    # ----- numbers -----------------------------------------------------------------------
    def number(self, tok: str, line: int, what: str) -> float:
        if _NUM_RE.fullmatch(tok):
            v = float(tok)
            if math.isfinite(v):
                return v
            raise self.err(f"{what}: value {tok!r} overflows (not finite)", line)
        if _is_float(tok):
            raise self.err(f"{what}: non-finite value {tok!r}", line)
        raise self.err(f"{what}: {tok!r} is not a number", line)

    # ----- whole file -------------------------------------------------------------------
    def parse(self) -> BvhMotion:
        stmts: list[tuple[int, list[str]]] = []
        motion_line: int | None = None
        last_line = 0
        for i, raw in enumerate(self.lines):
            toks = _TOKEN_RE.findall(raw)
            if not toks:
                continue
            last_line = i + 1
            if toks[0].upper() == "MOTION":
                if len(toks) > 1:
                    raise self.err(f"unexpected {toks[1]!r} after MOTION (it must be alone on its line)", i + 1)
                motion_line = i + 1
                break
            cur: list[str] = []
            for t in toks:
                if t in "{}":
                    if cur:
                        stmts.append((i + 1, cur))
                        cur = []
                    stmts.append((i + 1, [t]))
                else:
                    cur.append(t)
            if cur:
                stmts.append((i + 1, cur))
        if last_line == 0:
            raise self.err("empty file", 1)
        joints = self.hierarchy(stmts, motion_line, last_line)
        if motion_line is None:
            raise self.err("missing MOTION section after the hierarchy", last_line)
        frame_time, rows = self.motion(motion_line, sum(len(j.channels) for j in joints))
        return BvhMotion(joints=joints, frame_time_s=frame_time, frames=rows, path=self.path)

    # ----- HIERARCHY --------------------------------------------------------------------
    def hierarchy(self, stmts: list[tuple[int, list[str]]], motion_line: int | None,
                  last_line: int) -> list[BvhJoint]:
        if not stmts:
            raise self.err("missing HIERARCHY: the file starts with MOTION", motion_line)
        line, toks = stmts[0]
        if toks[0].upper() != "HIERARCHY":
            raise self.err(f"missing HIERARCHY: the file starts with {toks[0]!r}", line)
        if len(toks) > 1:
            raise self.err(f"unexpected {toks[1]!r} after HIERARCHY", line)
        h = _HierarchyBuilder(self)
        for line, toks in stmts[1:]:
            h.statement(line, toks)
        return h.joints(motion_line if motion_line is not None else last_line)

    def channels(self, toks: list[str], line: int) -> tuple[str, ...]:
        if len(toks) < 2:
            raise self.err("CHANNELS without a count", line)
        if not re.fullmatch(r"[+-]?\d+", toks[1]):
            raise self.err(f"wrong channel count {toks[1]!r}: expected an integer 0 to 6", line)
        n = int(toks[1])
        if not 0 <= n <= 6:
            raise self.err(f"wrong channel count {n}: expected 0 to 6", line)
        names = toks[2:]
        if len(names) != n:
            raise self.err(f"wrong channel count: CHANNELS {n} but {len(names)} name(s) follow", line)
        out = []
        for c in names:
            canon = _CHANNEL_BY_LOWER.get(c.lower())
            if canon is None:
                raise self.err(f"unknown channel name {c!r} (expected {', '.join(CHANNEL_NAMES)})", line)
            if canon in out:
                raise self.err(f"channel {canon} listed twice", line)
            out.append(canon)
        return tuple(out)

    # ----- MOTION ------------------------------------------------------------------------
    def _next_nonblank(self, start: int) -> int | None:
        """0-based index of the first non-blank line at or after ``start``."""
        for i in range(start, len(self.lines)):
            if self.lines[i].strip():
                return i
        return None

    def motion(self, motion_line: int, n_channels: int) -> tuple[float, np.ndarray]:
        i = self._next_nonblank(motion_line)
        if i is None:
            raise self.err("missing 'Frames: N' after MOTION", motion_line)
        m = _FRAMES_RE.fullmatch(self.lines[i])
        if m is None:
            raise self.err(f"expected 'Frames: N' after MOTION, found {self.lines[i].strip()[:40]!r}", i + 1)
        if m.group(2) or not re.fullmatch(r"\+?\d+", m.group(1)):
            raise self.err(f"Frames: must be a whole number >= 0, got {(m.group(1) + ' ' + m.group(2)).strip()!r}",
                           i + 1)
        n_frames = int(m.group(1))

        frames_line = i + 1
        i = self._next_nonblank(i + 1)
        if i is None:
            raise self.err("missing 'Frame Time: dt' after Frames:", frames_line)
        m = _FRAME_TIME_RE.fullmatch(self.lines[i])
        if m is None:
            raise self.err(f"expected 'Frame Time: dt' after Frames:, found {self.lines[i].strip()[:40]!r}", i + 1)
        if m.group(2) or not m.group(1):
            raise self.err(f"Frame Time: needs one number, got {(m.group(1) + ' ' + m.group(2)).strip()!r}", i + 1)
        dt = self.number(m.group(1), i + 1, "Frame Time")
        if not dt > 0:
            raise self.err(f"Frame Time must be > 0 s, got {m.group(1)}", i + 1)

        last = i + 1  # 1-based line of the last thing read
        rows: list[np.ndarray] = []
        for k in range(i + 1, len(self.lines)):
            raw = self.lines[k]
            if not raw.strip():
                continue
            ln = k + 1
            if len(rows) >= n_frames:
                raise self.err(f"more motion rows than 'Frames: {n_frames}' says (extra row here)", ln)
            if n_channels == 0:
                raise self.err("a motion row, but the hierarchy declares no channels", ln)
            if _ROW_RE.fullmatch(raw) is None:
                self._bad_row(raw, ln, len(rows) + 1)
            vals = raw.split()
            if len(vals) != n_channels:
                raise self.err(f"motion row {len(rows) + 1} has {len(vals)} values, expected {n_channels} "
                               f"(the sum of the CHANNELS counts)", ln)
            row = np.array(vals, dtype=np.float64)
            if not np.isfinite(row).all():
                bad = vals[int(np.flatnonzero(~np.isfinite(row))[0])]
                raise self.err(f"motion row {len(rows) + 1}: value {bad!r} overflows (not finite)", ln)
            rows.append(row)
            last = ln
        if n_channels == 0:
            return dt, np.zeros((n_frames, 0))
        if len(rows) < n_frames:
            raise self.err(f"truncated: 'Frames: {n_frames}' but the file ends after {len(rows)} motion row(s)",
                           last)
        frames = np.array(rows, dtype=np.float64).reshape(n_frames, n_channels)
        return dt, frames

    def _bad_row(self, raw: str, line: int, row: int) -> None:
        for tok in raw.split():
            if not _NUM_RE.fullmatch(tok):
                if _is_float(tok):
                    raise self.err(f"motion row {row}: non-finite value {tok!r}", line)
                raise self.err(f"motion row {row}: {tok!r} is not a number", line)
        raise self.err(f"motion row {row}: unreadable", line)  # pragma: no cover - regex and split agree


def _is_float(tok: str) -> bool:
    try:
        float(tok)
    except ValueError:
        return False
    return True


# ---------------------------------------------------------------------------------------
# rotations -> angles


def _parse_axes(axes: Sequence[str]) -> tuple[list[int], np.ndarray]:
    """``('y', '-x', 'y')`` -> base axis indices [1, 0, 1] and signs [1, -1, 1]."""
    if not 1 <= len(axes) <= 3:
        raise ValueError(f"need 1 to 3 axes, got {tuple(axes)!r}")
    idx, signs = [], []
    for a in axes:
        s = str(a).strip().lower()
        neg = s.startswith("-")
        base = s.lstrip("+-")
        if base not in _AXIS_INDEX or len(s) - len(base) > 1:
            raise ValueError(f"unknown axis {a!r} in {tuple(axes)!r}; use x, y, z, optionally signed")
        idx.append(_AXIS_INDEX[base])
        signs.append(-1.0 if neg else 1.0)
    for p, n in zip(idx, idx[1:]):
        if p == n:
            raise ValueError(f"degenerate axis list {tuple(axes)!r}: the same axis twice in a row")
    return idx, np.array(signs)


def _hinge_angle(i: int, M: np.ndarray) -> np.ndarray:
    """Angle of the rotation about axis ``i`` nearest to M (..., 3, 3) (exact if M is one)."""
    j, k = (i + 1) % 3, (i + 2) % 3
    return np.arctan2(M[..., k, j] - M[..., j, k], M[..., j, j] + M[..., k, k])


def _rot(i: int, a: np.ndarray) -> np.ndarray:
    return axis_rotation(_AXIS_NAMES[i], a)


def _candidates(idx: list[int], R: np.ndarray, a_fixed: np.ndarray | float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """All solution branches for unsigned axes ``idx``: (..., m, n) angles [rad], and a
    (...,) flag for gimbal lock (where the first angle is set to ``a_fixed``)."""
    R = np.asarray(R, dtype=float)
    lead = R.shape[:-2]
    n = len(idx)
    if n == 1:
        return _hinge_angle(idx[0], R)[..., None, None], np.zeros(lead, dtype=bool)
    i, j = idx[0], idx[1]
    if n == 2:
        k = 3 - i - j
        s = 1.0 if (j - i) % 3 == 1 else -1.0
        # R e_j = Ri(a) e_j = cos(a) e_j + s sin(a) e_k
        num, den = s * R[..., k, j], R[..., j, j]
        sing = np.hypot(num, den) < _SINGULAR_EPS
        a = np.where(sing, a_fixed, np.arctan2(num, den))
        b = _hinge_angle(j, np.swapaxes(_rot(i, a), -1, -2) @ R)
        return np.stack([a, b], axis=-1)[..., None, :], sing
    k = idx[2]
    if k != i:  # Tait-Bryan: R = Ri(a) Rj(b) Rk(c)
        s = 1.0 if (j - i) % 3 == 1 else -1.0
        cb = np.hypot(R[..., j, k], R[..., k, k])
        b = np.arctan2(s * R[..., i, k], cb)
        sing = cb < _SINGULAR_EPS
        a = np.where(sing, a_fixed, np.arctan2(-s * R[..., j, k], R[..., k, k]))
        a2, b2 = a + np.pi, np.pi - b
    else:  # proper Euler: R = Ri(a) Rj(b) Ri(c)
        kk = 3 - i - j
        s = 1.0 if (j - i) % 3 == 1 else -1.0
        sb = np.hypot(R[..., j, i], R[..., kk, i])
        b = np.arctan2(sb, R[..., i, i])
        sing = sb < _SINGULAR_EPS
        a = np.where(sing, a_fixed, np.arctan2(R[..., j, i], -s * R[..., kk, i]))
        a2, b2 = a + np.pi, -b
    out = []
    for aa, bb in ((a, b), (a2, b2)):
        M = np.swapaxes(_rot(j, bb), -1, -2) @ np.swapaxes(_rot(i, aa), -1, -2) @ R
        out.append(np.stack([aa, bb, _hinge_angle(k, M)], axis=-1))
    return np.stack(out, axis=-2), sing


def _wrap_to(x: np.ndarray, ref: np.ndarray) -> np.ndarray:
    """``x`` shifted by multiples of 2 pi to lie nearest ``ref``."""
    return x + 2 * np.pi * np.round((ref - x) / (2 * np.pi))


def _wrap_pi(x: np.ndarray) -> np.ndarray:
    """Into (-pi, pi]."""
    return np.pi - np.mod(np.pi - x, 2 * np.pi)


def _pick(cands: np.ndarray, prev: np.ndarray | None, lower: np.ndarray | None,
          upper: np.ndarray | None) -> np.ndarray:
    """Choose one branch (m, n) -> (n,): nearest ``prev`` if given, else the one that best
    fits [lower, upper] (then nearest the range middle), else the principal one."""
    if prev is not None:
        shifted = _wrap_to(cands, prev)
        cost = np.sum((shifted - prev) ** 2, axis=-1)
        return shifted[int(np.argmin(cost))]
    if lower is not None and upper is not None:
        mid = 0.5 * (lower + upper)
        shifted = _wrap_to(cands, mid)  # inside the range if any 2 pi shift is
        viol = np.maximum(lower - shifted, 0) + np.maximum(shifted - upper, 0)
        score = [(round(float(np.sum(v)), 12), float(np.sum((c - mid) ** 2))) for v, c in zip(viol, shifted)]
        return shifted[min(range(len(score)), key=score.__getitem__)]
    return _wrap_pi(cands[0])


def _signed_limits(signs: np.ndarray, lower, upper) -> tuple[np.ndarray | None, np.ndarray | None]:
    if lower is None or upper is None:
        return None, None
    lo = np.asarray(lower, dtype=float).reshape(-1)
    hi = np.asarray(upper, dtype=float).reshape(-1)
    if lo.size != signs.size or hi.size != signs.size:
        raise ValueError(f"need {signs.size} lower and upper limits, got {lo.size} and {hi.size}")
    lo = np.where(np.isfinite(lo), lo, -np.pi)
    hi = np.where(np.isfinite(hi), hi, np.pi)
    return np.where(signs > 0, lo, -hi), np.where(signs > 0, hi, -lo)


def angles_for_axes(axes: Sequence[str], R: np.ndarray, prev: np.ndarray | None = None,
                    lower: np.ndarray | None = None, upper: np.ndarray | None = None) -> np.ndarray:
    """Hinge angles [rad] for an axis list such that ``R = R_ax0(a0) @ R_ax1(a1) @ R_ax2(a2)``.

    ``axes``: 1 to 3 axis names in the rotation's own frame, ``'x' 'y' 'z'`` (either case),
    optionally signed (a rotation about ``'-x'`` by ``a`` is a rotation about ``'x'`` by
    ``-a``): Tait-Bryan (``('y', 'x', 'z')``), proper Euler (``('y', '-x', 'y')``), two
    distinct axes, or one (a hinge: the angle of the nearest rotation about that axis).
    ``R``: a 3x3 rotation matrix.

    Three axes have two solution branches (and any angle may move by 2 pi). With
    ``prev`` (the previous frame's angles [rad]) the branch and the 2 pi shifts nearest
    ``prev`` are chosen; without it, with ``lower``/``upper`` [rad] the branch that best
    fits the range; with neither, the principal branch with angles in (-pi, pi]. At
    gimbal lock the first angle is kept at ``prev[0]`` (else the middle of its range,
    else 0) and the others take up the rotation.
    """
    idx, signs = _parse_axes(axes)
    R = np.asarray(R, dtype=float)
    if R.shape != (3, 3):
        raise ValueError(f"R must be 3x3, got shape {R.shape}")
    p = None if prev is None else np.asarray(prev, dtype=float).reshape(-1) * signs
    if p is not None and p.size != signs.size:
        raise ValueError(f"prev needs {signs.size} angles, got {p.size}")
    lo, hi = _signed_limits(signs, lower, upper)
    a_fixed = p[0] if p is not None else (0.5 * (lo[0] + hi[0]) if lo is not None else 0.0)
    cands, _ = _candidates(idx, R, a_fixed)
    return _pick(cands, p, lo, hi) * signs


def angle_tracks_for_axes(axes: Sequence[str], R: np.ndarray, lower: np.ndarray | None = None,
                          upper: np.ndarray | None = None, start: np.ndarray | None = None) -> np.ndarray:
    """Continuous angle tracks (F, n) [rad] for rotations ``R`` (F, 3, 3) over time.

    Frame 0 is solved as :func:`angles_for_axes` with ``prev=start`` (or the limits);
    every later frame takes the branch and 2 pi shifts nearest the frame before, so the
    tracks have no 2 pi jumps and do not flip branch at ``|middle angle| = 90`` deg.
    """
    idx, signs = _parse_axes(axes)
    R = np.asarray(R, dtype=float)
    if R.ndim != 3 or R.shape[1:] != (3, 3):
        raise ValueError(f"R must be (F, 3, 3), got shape {R.shape}")
    F = R.shape[0]
    if F == 0:
        return np.zeros((0, len(idx)))
    lo, hi = _signed_limits(signs, lower, upper)
    prev = None if start is None else np.asarray(start, dtype=float).reshape(-1) * signs
    a0 = prev[0] if prev is not None else (0.5 * (lo[0] + hi[0]) if lo is not None else 0.0)
    cands, sing = _candidates(idx, R, a0)
    if prev is None:
        prev = _pick(cands[0], None, lo, hi)
    # the frame-to-frame choice in plain floats: this loop is the hot path of an export
    p = [float(x) for x in prev]
    cl = cands.tolist()
    sing_l = sing.tolist()
    rows = []
    for f in range(F):
        c = cl[f]
        if sing_l[f]:
            c = _candidates(idx, R[f], p[0])[0].tolist()
        best, best_cost = c[0], math.inf
        for cand in c:
            shifted = [x + _TWO_PI * round((y - x) / _TWO_PI) for x, y in zip(cand, p)]
            cost = sum((x - y) ** 2 for x, y in zip(shifted, p))
            if cost < best_cost:
                best, best_cost = shifted, cost
        p = best
        rows.append(best)
    return np.array(rows, dtype=float).reshape(F, len(idx)) * signs


def matrix_to_quat_xyzw(R: np.ndarray) -> np.ndarray:
    """Rotation matrices (..., 3, 3) -> unit quaternions (..., 4) as x, y, z, w (w >= 0)."""
    R = np.asarray(R, dtype=float)
    m00, m11, m22 = R[..., 0, 0], R[..., 1, 1], R[..., 2, 2]
    tr = m00 + m11 + m22
    # Shepperd: build from the largest of 4 w^2, x^2, y^2, z^2 candidates
    c = np.stack([1 + tr, 1 + m00 - m11 - m22, 1 - m00 + m11 - m22, 1 - m00 - m11 + m22], axis=-1)
    best = np.argmax(c, axis=-1)
    q = np.zeros(R.shape[:-2] + (4,))
    d = {  # 4 * (w, x, y, z) * component for each choice
        0: (c[..., 0], R[..., 2, 1] - R[..., 1, 2], R[..., 0, 2] - R[..., 2, 0], R[..., 1, 0] - R[..., 0, 1]),
        1: (R[..., 2, 1] - R[..., 1, 2], c[..., 1], R[..., 0, 1] + R[..., 1, 0], R[..., 0, 2] + R[..., 2, 0]),
        2: (R[..., 0, 2] - R[..., 2, 0], R[..., 0, 1] + R[..., 1, 0], c[..., 2], R[..., 1, 2] + R[..., 2, 1]),
        3: (R[..., 1, 0] - R[..., 0, 1], R[..., 0, 2] + R[..., 2, 0], R[..., 1, 2] + R[..., 2, 1], c[..., 3]),
    }
    for b, (w, x, y, z) in d.items():
        sel = best == b
        v = np.stack([x, y, z, w], axis=-1)
        q = np.where(sel[..., None], v, q)
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(q[..., 3:4] < 0, -q, q)


# ---------------------------------------------------------------------------------------
# BVH -> rig configurations


def rig_q_from_bvh(rig: Any, motion: BvhMotion, unit_m: float = 0.01,
                   names: dict[str, str] | None = None) -> np.ndarray:
    """Pinocchio configurations (F, rig.nq) [m, rad] from a BVH written for ``rig``.

    The BVH must name its joints after the rig's segments (or ``names`` maps segment
    name -> BVH joint name, as given to :class:`exporters.bvh.BvhExporter`), use BVH axes
    (Y up, facing +Z, left +X) and have the rig's rest pose at zero rotation, as
    :class:`~exporters.bvh.BvhExporter` writes. Extra BVH joints are allowed; each rig
    joint's rotation is taken relative to its rig parent's BVH joint. Offsets in the file
    are not used (the rig's own bone lengths are). ``unit_m``: metres per file unit
    (0.01 for cm).

    Each joint's angles follow its own axis list (:func:`angle_tracks_for_axes`): frame 0
    picks the branch inside the joint's range, later frames the branch nearest the frame
    before. The root takes the BVH root joint's world position and rotation (quaternion
    xyzw, sign kept continuous). Raises :class:`BvhError` listing the rig joints the
    file lacks.
    """
    if not (isinstance(unit_m, (int, float)) and math.isfinite(unit_m) and unit_m > 0):
        raise BvhError(f"unit_m must be a number > 0 (metres per file unit), got {unit_m!r}", path=motion.path)
    names = dict(names or {})
    by_name = {j.name: i for i, j in enumerate(motion.joints)}
    want = {s.name: names.get(s.name, s.name) for s in rig.segments}
    missing = [f"{b}" if b == s else f"{b} (for {s})" for s, b in want.items() if b not in by_name]
    if missing:
        raise BvhError(f"the BVH lacks rig {rig.name!r} joint(s): {short_list(missing)}; the file has: "
                       f"{short_list(motion.joint_names)}", path=motion.path)
    jidx = {s: by_name[b] for s, b in want.items()}
    F = motion.n_frames
    Rw, pw = motion.world_transforms()
    q = np.zeros((F, rig.nq))
    root = rig.root
    r = jidx[root.name]
    q[:, 0:3] = vec_from_bvh_cm(pw[:, r], unit_m)
    quat = matrix_to_quat_xyzw(rot_from_bvh(Rw[:, r]))
    for f in range(1, F):  # keep the quaternion sign continuous
        if np.dot(quat[f], quat[f - 1]) < 0:
            quat[f] = -quat[f]
    q[:, 3:7] = quat
    for seg in rig.joints:
        j, jp = jidx[seg.name], jidx[seg.parent]
        R_rel = np.swapaxes(Rw[:, jp], -1, -2) @ Rw[:, j]
        q[:, seg.idx_q:seg.idx_q + seg.nq] = angle_tracks_for_axes(
            seg.axes, rot_from_bvh(R_rel), lower=seg.lower_rad, upper=seg.upper_rad)
    return q
