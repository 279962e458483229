"""BVH motion capture (Biovision Hierarchy): import and export.

Reads any rotation channel order on each joint, 3 or 6 (or any subset of the six)
channels on any joint, CRLF or LF line endings and tabs or spaces. Position channels
give the joint's local translation in place of its ``OFFSET`` (the root's become the
root translation; on other joints — Bandai-Namco files carry them everywhere — they
become per-joint translations). ``End Site`` entries become leaf joints without
channels named ``<parent>_end``. Euler angles → quaternions is done in the Rust core
(``euler_to_quat``, vectorised). Every error names the file, line and token.
"""

from __future__ import annotations

import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from layeranim_rs._core import FormatError, Skeleton, euler_to_quat, quat_to_euler
from layeranim_rs.io.atomic import write_bytes

_POS = {"xposition": 0, "yposition": 1, "zposition": 2}
_ROT = {"xrotation": "X", "yrotation": "Y", "zrotation": "Z"}
_CANON = {
    "xposition": "Xposition",
    "yposition": "Yposition",
    "zposition": "Zposition",
    "xrotation": "Xrotation",
    "yrotation": "Yrotation",
    "zrotation": "Zrotation",
}


@dataclass
class BvhJoint:
    """One joint of a BVH hierarchy as written in the file."""

    name: str
    parent: int
    offset: list[float]
    channels: list[str] = field(default_factory=list)
    end_site: bool = False
    line: int = 0


@dataclass
class BvhData:
    """A parsed BVH file before conversion: hierarchy, channel layout and raw values."""

    joints: list[BvhJoint]
    frame_time: float
    values: np.ndarray  # (frames, channels) float64, in file order


class _Tokens:
    def __init__(self, text: str, path: str) -> None:
        self.path = path
        self.items: list[tuple[str, int]] = []
        self.lines = text.splitlines()
        self.pos = 0
        self.motion_line = len(self.lines)
        for i, line in enumerate(self.lines):
            toks = line.split()
            if toks and toks[0].upper() == "MOTION":
                self.items.append(("MOTION", i + 1))
                self.motion_line = i + 1
                break
            self.items.extend((t, i + 1) for t in toks)

    def error(self, line: int, msg: str) -> FormatError:
        return FormatError(f"{self.path}:{line}: {msg}")

    def peek(self) -> tuple[str, int]:
        if self.pos >= len(self.items):
            return ("", len(self.lines))
        return self.items[self.pos]

    def next(self, what: str) -> tuple[str, int]:
        tok, line = self.peek()
        if not tok:
            raise self.error(line, f"unexpected end of file, expected {what}")
        self.pos += 1
        return tok, line

    def name(self, what: str) -> tuple[str, int]:
        """A joint name: every token up to the end of its line (names may hold spaces)."""
        tok, line = self.next(what)
        if tok == "{":
            raise self.error(line, f"expected {what}, got '{{'")
        parts = [tok]
        while self.pos < len(self.items) and self.items[self.pos][1] == line:
            if self.items[self.pos][0] == "{":
                break
            parts.append(self.items[self.pos][0])
            self.pos += 1
        return " ".join(parts), line

    def expect(self, word: str) -> int:
        tok, line = self.next(repr(word))
        if tok.upper() != word.upper():
            raise self.error(line, f"expected {word!r}, got {tok!r}")
        return line

    def number(self, what: str) -> float:
        tok, line = self.next(what)
        try:
            v = float(tok)
        except ValueError:
            raise self.error(line, f"expected a number ({what}), got {tok!r}") from None
        if not np.isfinite(v):
            raise self.error(line, f"{what} is not finite: {tok!r}")
        return v


def _parse_channels(t: _Tokens, joint: BvhJoint) -> None:
    name = joint.name
    t.next("CHANNELS")
    ctok, cline = t.next("channel count")
    try:
        n = int(ctok)
    except ValueError:
        raise t.error(cline, f"expected a channel count, got {ctok!r}") from None
    if not 0 <= n <= 6:
        raise t.error(cline, f"channel count must be 0..6, got {ctok!r}")
    for _ in range(n):
        ch, chl = t.next("a channel name")
        key = ch.lower()
        if key not in _CANON:
            raise t.error(
                chl,
                f"joint {name!r} declares {n} channels but {ch!r} is not a channel name "
                "(Xposition … Zrotation); channel count mismatch?",
            )
        if _CANON[key] in joint.channels:
            raise t.error(chl, f"joint {name!r} lists channel {ch!r} twice")
        joint.channels.append(_CANON[key])
    rot = [c for c in joint.channels if c.endswith("rotation")]
    if len(rot) not in (0, 3):
        raise t.error(cline, f"joint {name!r} has {len(rot)} rotation channels; BVH needs 0 or 3")


# Largest hierarchy a BVH may declare (mocap rigs have 20-100 joints; hand and face
# rigs a few hundred). The hierarchy is parsed with an explicit stack, so depth is
# bounded only by this count; raise it (``layeranim_rs.io.bvh.MAX_JOINTS = …``) for
# bigger procedural rigs.
MAX_JOINTS = 100_000
# Shortest frame time read (1 MHz): a positive but tiny value such as 1e-320 would
# make the frame rate infinite.
MIN_FRAME_TIME = 1e-6


def _open_joint(t: _Tokens, joints: list[BvhJoint], parent: int, name: str, line: int) -> int:
    """``{``, then OFFSET and CHANNELS (either order, OFFSET required); returns the
    joint's index."""
    if len(joints) >= MAX_JOINTS:
        raise t.error(line, f"more than MAX_JOINTS = {MAX_JOINTS:,} joints")
    t.expect("{")
    idx = len(joints)
    joint = BvhJoint(name=name, parent=parent, offset=[0.0, 0.0, 0.0], line=line)
    joints.append(joint)
    seen_offset = seen_channels = False
    while True:
        tok, ln = t.peek()
        up = tok.upper()
        if up == "OFFSET" and not seen_offset:
            t.next("OFFSET")
            joint.offset = [t.number(f"OFFSET {c} of joint {name!r}") for c in "xyz"]
            seen_offset = True
        elif up == "CHANNELS" and not seen_channels:
            _parse_channels(t, joint)
            seen_channels = True
        else:
            break
    if not seen_offset:
        raise t.error(ln, f"expected 'OFFSET' in joint {name!r}, got {tok or 'end of file'!r}")
    return idx


def _parse_joint(t: _Tokens, joints: list[BvhJoint], parent: int, name: str, line: int) -> None:
    """The joint at the cursor and everything below it, with an explicit stack of
    open joints (a chain of thousands of joints must not exhaust Python's stack)."""
    stack = [_open_joint(t, joints, parent, name, line)]
    while stack:
        idx = stack[-1]
        name = joints[idx].name
        tok, ln = t.next("JOINT, End Site or '}'")
        up = tok.upper()
        if up == "}":
            stack.pop()
        elif up == "JOINT":
            child, cl = t.name("a joint name")
            stack.append(_open_joint(t, joints, idx, child, cl))
        elif up == "END":
            t.expect("Site")
            t.expect("{")
            t.expect("OFFSET")
            eoff = [t.number(f"End Site OFFSET {c} under {name!r}") for c in "xyz"]
            t.expect("}")
            if len(joints) >= MAX_JOINTS:
                raise t.error(ln, f"more than MAX_JOINTS = {MAX_JOINTS:,} joints")
            joints.append(
                BvhJoint(name=f"{name}_end", parent=idx, offset=eoff, end_site=True, line=ln)
            )
        elif up == "MOTION":
            raise t.error(
                ln, f"unbalanced braces: joint {name!r} is not closed with '}}' before MOTION"
            )
        elif up == "CHANNELS":
            raise t.error(ln, f"CHANNELS of joint {name!r} must come right after its OFFSET")
        else:
            raise t.error(ln, f"expected JOINT, End Site or '}}' in joint {name!r}, got {tok!r}")


def parse(text: str, path: str = "<bvh>") -> BvhData:
    """Parse BVH text (hierarchy and motion) without converting the values."""
    t = _Tokens(text, path)
    t.expect("HIERARCHY")
    joints: list[BvhJoint] = []
    tok, line = t.next("ROOT")
    if tok.upper() != "ROOT":
        raise t.error(line, f"expected ROOT, got {tok!r}")
    name, nl = t.name("the root's name")
    _parse_joint(t, joints, -1, name, nl)
    tok, line = t.peek()
    if tok.upper() == "ROOT":
        raise t.error(line, "several ROOT hierarchies are not supported (one skeleton per file)")
    if tok != "MOTION":
        raise t.error(
            line,
            f"expected MOTION after the hierarchy, got {tok or 'end of file'!r} "
            "(unbalanced braces?)",
        )
    # unique names for End Site joints
    seen: set[str] = set()
    for j in joints:
        if j.name in seen:
            if not j.end_site:
                raise t.error(j.line, f"joint name {j.name!r} is used twice")
            k = 2
            while f"{j.name}{k}" in seen:
                k += 1
            j.name = f"{j.name}{k}"
        seen.add(j.name)
    lines = t.lines
    i = t.motion_line  # index of the line after MOTION
    n_channels = sum(len(j.channels) for j in joints)

    def header(label: str) -> tuple[str, int]:
        nonlocal i
        while i < len(lines) and not lines[i].strip():
            i += 1
        if i >= len(lines):
            raise t.error(len(lines), f"unexpected end of file, expected {label!r}")
        s = lines[i].strip()
        i += 1
        if not s.lower().startswith(label.lower()):
            raise t.error(i, f"expected {label!r}, got {s!r}")
        return s[len(label) :].strip(), i

    ftok, fl = header("Frames:")
    try:
        frames = int(ftok)
    except ValueError:
        raise t.error(fl, f"expected a frame count after 'Frames:', got {ftok!r}") from None
    if frames < 0:
        raise t.error(fl, f"negative frame count {ftok!r}")
    ttok, tl = header("Frame Time:")
    try:
        frame_time = float(ttok)
    except ValueError:
        raise t.error(tl, f"expected a number after 'Frame Time:', got {ttok!r}") from None
    if not (np.isfinite(frame_time) and frame_time >= MIN_FRAME_TIME):
        raise t.error(
            tl, f"frame time must be at least {MIN_FRAME_TIME:g} s (MIN_FRAME_TIME), got {ttok!r}"
        )
    rows: list[list[str]] = []
    row_lines: list[int] = []
    while i < len(lines):
        s = lines[i].split()
        i += 1
        if not s:
            continue
        if len(rows) == frames:
            raise t.error(i, f"more frame lines than 'Frames: {frames}' declares")
        if len(s) != n_channels:
            raise t.error(
                i,
                f"frame {len(rows)} has {len(s)} values but the hierarchy declares "
                f"{n_channels} channels",
            )
        rows.append(s)
        row_lines.append(i)
    if len(rows) < frames:
        raise t.error(
            len(lines), f"'Frames: {frames}' declared but only {len(rows)} frame lines found"
        )
    try:
        values = np.array(rows, dtype=np.float64).reshape(frames, n_channels)
    except ValueError:
        for r, ln in zip(rows, row_lines, strict=True):
            for tok in r:
                try:
                    float(tok)
                except ValueError:
                    raise t.error(ln, f"expected a number, got {tok!r}") from None
        raise
    if not np.isfinite(values).all():
        r = int(np.argwhere(~np.isfinite(values))[0][0])
        raise t.error(row_lines[r], "frame values must be finite (found NaN or infinity)")
    return BvhData(joints=joints, frame_time=frame_time, values=values)


def to_motion_arrays(data: BvhData, scale: float = 1.0) -> dict[str, Any]:
    """Convert parsed BVH data to skeleton arrays and quaternion motion."""
    joints = data.joints
    nj = len(joints)
    frames = data.values.shape[0]
    offsets = np.array([j.offset for j in joints], dtype=np.float64) * scale
    rotations = np.zeros((frames, nj, 4))
    rotations[..., 3] = 1.0
    root_t = np.repeat(offsets[:1], frames, axis=0)
    translations = None
    if any(any(c.endswith("position") for c in j.channels) for j in joints[1:]):
        translations = np.repeat(offsets[None, :, :], frames, axis=0)
    col = 0
    orders: list[str | None] = []
    for ji, j in enumerate(joints):
        rot_cols: list[int] = []
        order = ""
        for c in j.channels:
            key = c.lower()
            if key in _POS:
                v = data.values[:, col] * scale
                if ji == 0:
                    root_t[:, _POS[key]] = v
                else:
                    assert translations is not None
                    translations[:, ji, _POS[key]] = v
            else:
                rot_cols.append(col)
                order += _ROT[key]
            col += 1
        orders.append(order or None)
        if rot_cols:
            ang = np.ascontiguousarray(data.values[:, rot_cols])
            rotations[:, ji] = euler_to_quat(ang, order)
    skel = Skeleton([j.name for j in joints], [j.parent for j in joints], offsets)
    return {
        "skeleton": skel,
        "frame_time": data.frame_time,
        "local_rotations": rotations,
        "root_translations": root_t,
        "local_translations": translations,
        "channels": [list(j.channels) for j in joints],
        "end_sites": [j.end_site for j in joints],
        "orders": orders,
    }


def read(path: str | os.PathLike[str], scale: float = 1.0) -> dict[str, Any]:
    """Read a BVH file into the arrays of a :class:`~layeranim_rs.motion.Motion`."""
    p = Path(path)
    try:
        text = p.read_bytes().decode("utf-8-sig")
    except UnicodeDecodeError as e:
        raise FormatError(f"{p}: byte {e.start}: not UTF-8/ASCII text") from None
    return to_motion_arrays(parse(text, str(p)), scale)


def _num(v: float) -> str:
    r = repr(float(v))
    return "0" if r in ("0.0", "-0.0") else (r[:-2] if r.endswith(".0") else r)


def write(
    path: str | os.PathLike[str],
    skeleton: Skeleton,
    local_rotations: np.ndarray,
    root_translations: np.ndarray,
    frame_time: float,
    local_translations: np.ndarray | None = None,
    channels: list[list[str]] | None = None,
    end_sites: list[bool] | None = None,
    scale: float = 1.0,
    root_offset: bool = False,
) -> None:
    """Write a BVH file atomically. ``channels`` per joint (default: the root
    ``Xposition Yposition Zposition Zrotation Yrotation Xrotation``, other joints
    ``Zrotation Yrotation Xrotation``, plus position channels where
    ``local_translations`` differ from the offsets); leaf joints flagged in
    ``end_sites`` are written as ``End Site``. Numbers are written with the shortest
    exact representation, so reading the file back gives the same values.

    The root's position channels hold its absolute position, and its ``OFFSET`` is
    written as zero (unless ``root_offset``, for a skeleton file whose hierarchy is
    what matters): readers differ on whether the channels replace the OFFSET (this
    reader, Blender) or add to it (some viewers), and with a zero OFFSET every reader
    puts the root where it is instead of lifting it by the rest hip height."""
    names = skeleton.names
    parents = skeleton.parents
    nj = len(names)
    offsets = skeleton.rest_offsets / scale
    root_moves = channels is None or any(c.endswith("position") for c in channels[skeleton.root])
    if not root_offset and root_moves:
        offsets = offsets.copy()
        offsets[skeleton.root] = 0.0
    kids: list[list[int]] = [[] for _ in range(nj)]
    for j, p in enumerate(parents):
        if p >= 0:
            kids[p].append(j)
    if end_sites is None:
        end_sites = [False] * nj
    if channels is None:
        channels = []
        for j in range(nj):
            if end_sites[j] and not kids[j]:
                channels.append([])
            elif parents[j] < 0:
                channels.append(
                    ["Xposition", "Yposition", "Zposition", "Zrotation", "Yrotation", "Xrotation"]
                )
            else:
                ch = ["Zrotation", "Yrotation", "Xrotation"]
                if local_translations is not None and not np.allclose(
                    local_translations[:, j], skeleton.rest_offsets[j], rtol=0, atol=0
                ):
                    ch = ["Xposition", "Yposition", "Zposition", *ch]
                channels.append(ch)
    frames = local_rotations.shape[0]
    out: list[str] = ["HIERARCHY"]

    # the joints in file order: depth-first; BVH lists a joint's End Site with its kids
    def emit(j: int, depth: int) -> None:
        ind = "\t" * depth
        if end_sites[j] and not kids[j] and parents[j] >= 0:
            out.append(f"{ind}End Site")
            out.append(f"{ind}{{")
            out.append(f"{ind}\tOFFSET {' '.join(_num(v) for v in offsets[j])}")
            out.append(f"{ind}}}")
            return
        out.append(f"{ind}{'ROOT' if parents[j] < 0 else 'JOINT'} {names[j]}")
        out.append(f"{ind}{{")
        out.append(f"{ind}\tOFFSET {' '.join(_num(v) for v in offsets[j])}")
        ch = channels[j]
        if ch or parents[j] < 0:
            out.append(f"{ind}\tCHANNELS {len(ch)}{''.join(' ' + c for c in ch)}")
        for k in kids[j]:
            emit(k, depth + 1)
        out.append(f"{ind}}}")

    file_order: list[int] = []

    def walk(j: int) -> None:
        if not (end_sites[j] and not kids[j] and parents[j] >= 0):
            file_order.append(j)
        for k in kids[j]:
            walk(k)

    emit(skeleton.root, 0)
    walk(skeleton.root)
    cols: list[np.ndarray] = []
    for j in file_order:
        rot_order = "".join(c[0] for c in channels[j] if c.endswith("rotation"))
        euler = (
            quat_to_euler(np.ascontiguousarray(local_rotations[:, j]), rot_order)
            if rot_order
            else None
        )
        ri = 0
        for c in channels[j]:
            if c.endswith("position"):
                axis = "XYZ".index(c[0])
                if parents[j] < 0:
                    cols.append(root_translations[:, axis] / scale)
                elif local_translations is not None:
                    cols.append(local_translations[:, j, axis] / scale)
                else:
                    cols.append(np.full(frames, offsets[j, axis]))
            else:
                assert euler is not None
                cols.append(euler[:, ri])
                ri += 1
    out.append("MOTION")
    out.append(f"Frames: {frames}")
    out.append(f"Frame Time: {_num(frame_time)}")
    values = np.stack(cols, axis=1) if cols else np.zeros((frames, 0))
    out.extend(" ".join(map(repr, row)) for row in values.tolist())
    write_bytes(path, ("\n".join(out) + "\n").encode("ascii"))


# The registry's verbs (io/registry.py): a BVH file as a motion or as a skeleton.


def load_motion(path: str | os.PathLike[str], scale: float = 1.0) -> dict[str, Any]:
    """A BVH clip as the motion arrays (:func:`read`)."""
    return read(path, scale=scale)


def save_motion(motion: Any, path: str | os.PathLike[str], scale: float = 1.0) -> None:
    """Write the motion arrays of ``motion`` (a :class:`~layeranim_rs.motion.Motion`
    or anything with its attributes) as BVH."""
    write(
        path,
        motion.skeleton,
        motion.local_rotations,
        motion.root_translations,
        motion.frame_time,
        motion.local_translations,
        motion.channels,
        motion.end_sites,
        scale=scale,
    )


def load_skeleton(path: str | os.PathLike[str], scale: float = 1.0) -> Skeleton:
    """The hierarchy of a BVH file (its frames are read and checked too)."""
    s: Skeleton = read(path, scale=scale)["skeleton"]
    return s


def save_skeleton(skeleton: Skeleton, path: str | os.PathLike[str], scale: float = 1.0) -> None:
    """The hierarchy with one frame: the rest pose (a skeleton file keeps its root
    OFFSET, as skeleton readers expect)."""
    rot = skeleton.rest_rotations[None]
    root = skeleton.rest_offsets[skeleton.root][None]
    write(path, skeleton, np.ascontiguousarray(rot), root, 1.0 / 30, scale=scale, root_offset=True)
