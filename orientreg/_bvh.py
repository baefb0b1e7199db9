"""Biovision hierarchy (BVH) files: the animation and motion-capture exchange format.

Re-exported as :func:`orientreg.io.read_bvh` and :func:`orientreg.io.write_bvh`.

A BVH file has two parts::

    HIERARCHY
    ROOT Hips
    {
        OFFSET 0.0 0.0 0.0
        CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
        JOINT Chest
        {
            OFFSET 0.0 5.2 0.0
            CHANNELS 3 Zrotation Xrotation Yrotation
            End Site
            {
                OFFSET 0.0 3.9 0.0
            }
        }
    }
    MOTION
    Frames: 2
    Frame Time: 0.033333
    0 0 0 10 0 0 5 0 0
    0 0 0 20 0 0 5 0 0

the skeleton (each joint's offset from its parent, and its channels), then one
line per frame holding every channel's value in hierarchy order.  Rotation
channels are Euler angles in degrees, applied in the order listed, each about
an axis of the frame produced by the ones before it (intrinsic): ``Zrotation
Xrotation Yrotation`` is ``R = Rz(a) Rx(b) Ry(c)``, the intrinsic ``"ZXY"``
sequence of :meth:`scipy.spatial.transform.Rotation.from_euler`.  A vector
``v`` in a joint's frame is ``offset + t + R v`` in its parent's frame (``t``
the position channels, zero where the joint has none).
"""

import os
import warnings
from itertools import chain
from typing import NamedTuple, Optional

import numpy as np
import pandas as pd
from scipy.spatial.transform import Rotation

from orientreg import quaternion as oq
from orientreg._ragged import QUAT_COLUMNS
from orientreg._sto import format_numbers  # the .sto writer's number format

__all__ = ["read_bvh", "write_bvh", "Skeleton", "BVHJoint"]

_CHANNELS = {f"{a}{kind}".lower(): f"{a}{kind}" for a in "XYZ" for kind in ("position", "rotation")}


class BVHJoint(NamedTuple):
    """One joint of a :class:`Skeleton` (immutable)."""

    name: str
    parent: Optional[str]  # None for a root
    offset: tuple  # (x, y, z) from the parent's origin, in the parent's frame
    channels: tuple  # e.g. ("Zrotation", "Xrotation", "Yrotation")
    end_sites: tuple = ()  # End Site offsets, ((x, y, z), ...)


class Skeleton:
    """A BVH skeleton: its joints in file order (immutable).

    :func:`read_bvh` puts one in ``attrs["skeleton"]`` and :func:`write_bvh`
    takes it back.  Immutable, so that pandas copies it for free when it
    copies a table's ``attrs`` (a dict of lists would be deep-copied by
    every pandas operation).

    Parameters
    ----------
    joints : sequence of BVHJoint, of dicts with the same keys, or of tuples
        Parents before children; the names distinct.

    Examples
    --------
    >>> sk = Skeleton([{"name": "hip", "parent": None, "offset": (0, 0, 0),
    ...                 "channels": ("Zrotation", "Xrotation", "Yrotation")},
    ...                {"name": "knee", "parent": "hip", "offset": (0, -40, 0),
    ...                 "channels": ("Zrotation", "Xrotation", "Yrotation"),
    ...                 "end_sites": [(0, -40, 0)]}])
    >>> sk
    Skeleton(2 joints: hip, knee)
    >>> sk["knee"].parent, sk["knee"].offset
    ('hip', (0.0, -40.0, 0.0))
    >>> sk.to_frame()[["offset_x", "offset_y", "offset_z", "channels"]]
           offset_x  offset_y  offset_z                       channels
    joint
    hip         0.0       0.0       0.0  Zrotation Xrotation Yrotation
    knee        0.0     -40.0       0.0  Zrotation Xrotation Yrotation
    >>> sk.to_frame()["parent"].isna().tolist()  # the root has none (None or NaN by pandas version)
    [True, False]
    """

    __slots__ = ("joints", "_index")

    def __init__(self, joints):
        if isinstance(joints, Skeleton):
            joints = joints.joints
        out = []
        for i, j in enumerate(joints):
            if isinstance(j, dict):
                try:
                    j = BVHJoint(j["name"], j["parent"], j["offset"], j["channels"],
                                 j.get("end_sites", ()))
                except KeyError as err:
                    raise ValueError(f"skeleton joint {i} has no {err.args[0]!r}") from None
            elif not isinstance(j, BVHJoint):
                j = BVHJoint(*j)
            try:
                offset = tuple(float(x) for x in j.offset)
                sites = tuple(tuple(float(x) for x in e) for e in j.end_sites)
                channels = tuple(str(c) for c in j.channels)
            except (TypeError, ValueError) as err:
                raise ValueError(f"skeleton joint {i} ({j.name!r}): {err}") from None
            out.append(BVHJoint(str(j.name), None if j.parent is None else str(j.parent),
                                offset, channels, sites))
        object.__setattr__(self, "joints", tuple(out))
        object.__setattr__(self, "_index", {j.name: k for k, j in enumerate(out)})

    def __setattr__(self, name, value):
        raise AttributeError("a Skeleton is immutable")

    def __deepcopy__(self, memo):
        return self

    def __copy__(self):
        return self

    def __eq__(self, other):
        return isinstance(other, Skeleton) and self.joints == other.joints

    def __hash__(self):
        return hash(self.joints)

    def __len__(self):
        return len(self.joints)

    def __iter__(self):
        return iter(self.joints)

    def __getitem__(self, name):
        return self.joints[self._index[name]]

    @property
    def names(self):
        """Joint names, in file order."""
        return [j.name for j in self.joints]

    def __repr__(self):
        names = self.names
        shown = ", ".join(names[:6]) + (", ..." if len(names) > 6 else "")
        return f"Skeleton({len(names)} joints: {shown})"

    def to_frame(self):
        """One row per joint: ``parent``, ``offset_x, offset_y, offset_z``, ``channels``."""
        return pd.DataFrame(
            {"parent": [j.parent for j in self.joints],
             "offset_x": [j.offset[0] for j in self.joints],
             "offset_y": [j.offset[1] for j in self.joints],
             "offset_z": [j.offset[2] for j in self.joints],
             "channels": [" ".join(j.channels) for j in self.joints]},
            index=pd.Index(self.names, name="joint"))


class _Lines:
    """The hierarchy's lines as (line number, tokens), with a cursor."""

    def __init__(self, path, lines, start, stop):
        self.path = path
        self.items = [(i + 1, ln.split()) for i, ln in enumerate(lines[start:stop], start)
                      if ln.strip()]
        self.k = 0

    def next(self, what):
        if self.k == len(self.items):
            raise ValueError(f"{self.path!r}: the hierarchy ends before {what} "
                             "(a truncated file, or a missing MOTION line?)")
        item = self.items[self.k]
        self.k += 1
        return item

    def fail(self, line, msg):
        raise ValueError(f"{self.path!r} line {line}: {msg}")


def _floats(toks, n, lines, line, what):
    if len(toks) != n:
        lines.fail(line, f"{what} needs {n} numbers; got {len(toks)}")
    try:
        out = [float(x) for x in toks]
    except ValueError:
        lines.fail(line, f"{what} {' '.join(toks)!r} is not {n} numbers")
    if not np.all(np.isfinite(out)):
        lines.fail(line, f"{what} {' '.join(toks)!r} is not finite")
    return out


_MAX_DEPTH = 200  # nesting of joints; real skeletons are a few tens deep


def _parse_joint(lines, line, kind, name, parent, joints, depth=0):
    """Parse one ROOT/JOINT block (its ``{`` onwards) into ``joints``; recursive."""
    if depth > _MAX_DEPTH:
        lines.fail(line, f"joints nested more than {_MAX_DEPTH} deep")
    if not name:
        lines.fail(line, f"{kind} has no name")
    if any(j["name"] == name for j in joints):
        lines.fail(line, f"joint name {name!r} is used twice")
    joint = {"name": name, "parent": parent, "offset": None, "channels": [],
             "end_sites": [], "line": line}
    joints.append(joint)
    ln, toks = lines.next(f"the '{{' of joint {name!r}")
    if toks != ["{"]:
        lines.fail(ln, f"expected '{{' to open joint {name!r}; got {' '.join(toks)!r}")
    while True:
        ln, toks = lines.next(f"the '}}' closing joint {name!r}")
        key = toks[0].upper()
        if key == "OFFSET":
            joint["offset"] = _floats(toks[1:], 3, lines, ln, f"the OFFSET of joint {name!r}")
        elif key == "CHANNELS":
            try:
                n = int(toks[1])
            except (IndexError, ValueError):
                lines.fail(ln, f"CHANNELS of joint {name!r} does not start with a count")
            names = toks[2:]
            if n != len(names) or n > 6:
                lines.fail(ln, f"joint {name!r} states CHANNELS {n} but names {len(names)} "
                               "channels" + (" (at most 6)" if n > 6 else ""))
            canon = []
            for c in names:
                if c.lower() not in _CHANNELS:
                    lines.fail(ln, f"joint {name!r}: unknown channel {c!r} (channels are "
                                   "Xposition, Yposition, Zposition, Xrotation, Yrotation, "
                                   "Zrotation)")
                canon.append(_CHANNELS[c.lower()])
            if len(set(canon)) != len(canon):
                lines.fail(ln, f"joint {name!r} names a channel twice: {names}")
            joint["channels"] = canon
        elif key == "JOINT":
            _parse_joint(lines, ln, "JOINT", " ".join(toks[1:]), name, joints, depth + 1)
        elif key == "END":
            if len(toks) < 2 or toks[1].upper() != "SITE":
                lines.fail(ln, f"expected 'End Site' in joint {name!r}; got {' '.join(toks)!r}")
            ln2, t2 = lines.next(f"the End Site of joint {name!r}")
            if t2 != ["{"]:
                lines.fail(ln2, f"expected '{{' to open the End Site of joint {name!r}")
            ln2, t2 = lines.next(f"the End Site of joint {name!r}")
            if t2[0].upper() != "OFFSET":
                lines.fail(ln2, f"the End Site of joint {name!r} needs an OFFSET")
            site = _floats(t2[1:], 3, lines, ln2, f"the End Site OFFSET of joint {name!r}")
            ln2, t2 = lines.next(f"the '}}' closing the End Site of joint {name!r}")
            if t2 != ["}"]:
                lines.fail(ln2, f"expected '}}' to close the End Site of joint {name!r}")
            joint["end_sites"].append(site)
        elif toks == ["}"]:
            break
        else:
            lines.fail(ln, f"unexpected {' '.join(toks)!r} in joint {name!r} (expected OFFSET, "
                           "CHANNELS, JOINT, End Site or '}')")
    if joint["offset"] is None:
        lines.fail(line, f"joint {name!r} has no OFFSET")


def _rotation_order(channels):
    return "".join(c[0] for c in channels if c.endswith("rotation"))


def read_bvh(path):
    """Read a BVH file into a long table of local joint rotations.

    Parameters
    ----------
    path : str or os.PathLike
        A Biovision hierarchy file (Blender, MotionBuilder, the CMU motion
        database, MakeHuman, :func:`write_bvh`).

    Returns
    -------
    pandas.DataFrame
        One row per frame and joint (frame-major, joints in file order):
        ``frame`` (0-based), ``time`` (``frame * Frame Time``, s), ``body``
        (Categorical, the joint names), ``qx, qy, qz, qw``: the joint's
        rotation in its parent's frame, from its rotation channels in the
        order listed, intrinsic, degrees (``Zrotation Xrotation Yrotation`` is
        ``Rotation.from_euler("ZXY", [z, x, y], degrees=True)``); made
        continuous over frames, per joint.  A joint without rotation channels
        has the identity.  ``x, y, z``: the joint's origin in its parent's
        frame, its OFFSET plus its position channels (zero where it has
        none).  ``attrs``: ``skeleton`` (a :class:`Skeleton`: per joint in
        file order ``name``, ``parent`` (None for a root), ``offset``,
        ``channels`` and ``end_sites``; :func:`write_bvh` takes it back),
        ``frame_time``, ``rate`` (its inverse), ``n_frames`` and ``path``.

    Raises
    ------
    FileNotFoundError
        If ``path`` does not exist.
    ValueError
        Naming the line (1-based) and the joint or channel: a file that
        does not start with ``HIERARCHY``, a missing ``{``, ``}``, OFFSET or
        ``MOTION``, a joint named twice, a CHANNELS count that differs from
        the names that follow, an unknown channel name, a missing or
        non-positive ``Frames:`` or ``Frame Time:``, fewer frame lines than
        ``Frames:`` states (a truncated file) or more, a frame line with the
        wrong number of values, or a value that is not a finite number.

    See Also
    --------
    write_bvh : the inverse.
    joint_orientation : the long table of two joints to one joint angle
        (for a parent and its direct child the local rotation is the child's
        row here already).

    Examples
    --------
    >>> import pathlib, tempfile
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "arm.bvh"
    >>> _ = p.write_text(
    ...     "HIERARCHY\\nROOT shoulder\\n{\\n OFFSET 0 0 0\\n"
    ...     " CHANNELS 3 Zrotation Xrotation Yrotation\\n JOINT elbow\\n {\\n"
    ...     "  OFFSET 0 -30 0\\n  CHANNELS 3 Zrotation Xrotation Yrotation\\n"
    ...     "  End Site\\n  {\\n   OFFSET 0 -25 0\\n  }\\n }\\n}\\n"
    ...     "MOTION\\nFrames: 2\\nFrame Time: 0.01\\n0 0 0 0 0 0\\n0 0 0 0 90 0\\n")
    >>> f = read_bvh(p)
    >>> f[["frame", "time", "body", "qx", "qw"]].round(6)
       frame  time      body        qx        qw
    0      0  0.00  shoulder  0.000000  1.000000
    1      0  0.00     elbow  0.000000  1.000000
    2      1  0.01  shoulder  0.000000  1.000000
    3      1  0.01     elbow  0.707107  0.707107
    >>> [(j.name, j.parent, j.offset) for j in f.attrs["skeleton"]]
    [('shoulder', None, (0.0, 0.0, 0.0)), ('elbow', 'shoulder', (0.0, -30.0, 0.0))]
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no such BVH file: {path!r}")
    with open(path, encoding="utf-8-sig", errors="replace") as fh:
        lines = fh.read().splitlines()
    first = next((i for i, ln in enumerate(lines) if ln.strip()), None)
    if first is None or lines[first].strip().upper() != "HIERARCHY":
        raise ValueError(f"{path!r} is not a BVH file: its first line is not HIERARCHY")
    motion = next((i for i, ln in enumerate(lines) if ln.strip().upper() == "MOTION"), None)
    if motion is None:
        raise ValueError(f"{path!r} has no MOTION line (a truncated BVH file?)")
    hier = _Lines(path, lines, first + 1, motion)
    joints = []
    while hier.k < len(hier.items):
        ln, toks = hier.next("a ROOT")
        if toks[0].upper() != "ROOT":
            hier.fail(ln, f"expected ROOT; got {' '.join(toks)!r}")
        _parse_joint(hier, ln, "ROOT", " ".join(toks[1:]), None, joints)
    if not joints:
        raise ValueError(f"{path!r}: the hierarchy has no ROOT joint")
    # MOTION: Frames: n, Frame Time: dt, then n lines
    rest = [(i + 1, lines[i]) for i in range(motion + 1, len(lines)) if lines[i].strip()]
    header = {}
    for key in ("frames:", "frame time:"):
        if not rest:
            raise ValueError(f"{path!r}: no '{key.title()}' line after MOTION (line {motion + 1})")
        ln, text = rest.pop(0)
        head, _, value = text.strip().partition(":")
        if head.strip().lower() + ":" != key:
            raise ValueError(f"{path!r} line {ln}: expected '{key.title()} ...'; got {text.strip()!r}")
        try:
            header[key] = float(value) if key == "frame time:" else int(value)
        except ValueError:
            raise ValueError(f"{path!r} line {ln}: {value.strip()!r} is not a "
                             + ("number of seconds" if key == "frame time:" else
                                "whole number of frames")) from None
        header[key + "line"] = ln
    n_frames, dt = header["frames:"], header["frame time:"]
    if n_frames < 1:
        raise ValueError(f"{path!r} line {header['frames:line']}: Frames: {n_frames}; "
                         "a BVH file needs at least one frame")
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"{path!r} line {header['frame time:line']}: Frame Time: {dt} is not "
                         "a positive number of seconds")
    if len(rest) < n_frames:
        raise ValueError(f"{path!r} is truncated: Frames: states {n_frames} frames, but "
                         f"{len(rest)} frame lines follow")
    if len(rest) > n_frames:
        raise ValueError(f"{path!r} line {rest[n_frames][0]}: more frame lines than the "
                         f"{n_frames} that Frames: states")
    width = [len(j["channels"]) for j in joints]
    n_ch = int(sum(width))
    toks = [text.split() for _, text in rest]
    counts = np.fromiter((len(t) for t in toks), dtype=np.intp, count=len(toks))
    wrong = np.flatnonzero(counts != n_ch)
    if wrong.size:
        i = int(wrong[0])
        raise ValueError(f"{path!r} line {rest[i][0]}: {counts[i]} values, but the hierarchy "
                         f"has {n_ch} channels")
    owner = np.repeat(np.arange(len(joints)), width)
    chan = list(chain.from_iterable(j["channels"] for j in joints))
    try:
        values = np.array(list(chain.from_iterable(toks)), dtype=float).reshape(n_frames, n_ch)
        bad = ~np.isfinite(values)
    except ValueError:
        values, bad = None, None
    if values is None or bad.any():
        for r, t in enumerate(toks):  # the error path only: find the cell
            for c, cell in enumerate(t):
                try:
                    ok = np.isfinite(float(cell))
                except ValueError:
                    ok = False
                if not ok:
                    raise ValueError(
                        f"{path!r} line {rest[r][0]}, joint {joints[owner[c]]['name']!r}, "
                        f"channel {chan[c]}: {cell!r} is not a finite number"
                    )
    n_j = len(joints)
    q = np.zeros((n_frames, n_j, 4))
    q[..., 3] = 1.0
    pos = np.broadcast_to(np.array([j["offset"] for j in joints]), (n_frames, n_j, 3)).copy()
    start = np.concatenate([[0], np.cumsum(width)[:-1]])
    by_order = {}
    for k, j in enumerate(joints):  # the joints, not the frames
        rot = [start[k] + c for c, ch in enumerate(j["channels"]) if ch.endswith("rotation")]
        for c, ch in enumerate(j["channels"]):
            if ch.endswith("position"):
                pos[:, k, "XYZ".index(ch[0])] += values[:, start[k] + c]
        order = _rotation_order(j["channels"])
        if order:
            by_order.setdefault(order, []).append((k, rot))
    for order, members in by_order.items():  # one conversion per channel order
        ks = [k for k, _ in members]
        cols = np.array([r for _, r in members])  # (n_members, len(order))
        ang = values[:, cols]  # (n_frames, n_members, len(order))
        try:
            R = Rotation.from_euler(order, ang.reshape(-1, len(order)), degrees=True)
        except ValueError as err:
            j = joints[ks[0]]
            raise ValueError(f"{path!r} line {j['line']}: joint {j['name']!r} has rotation "
                             f"channels in the order {order}, which is not an Euler sequence "
                             f"({err})") from None
        q[:, ks] = R.as_quat().reshape(n_frames, len(ks), 4)
    q = oq.make_continuous(q, axis=0)
    frame = np.repeat(np.arange(n_frames), n_j)
    names = [j["name"] for j in joints]
    out = pd.DataFrame({
        "frame": frame,
        "time": frame * dt,
        "body": pd.Categorical.from_codes(np.tile(np.arange(n_j), n_frames),
                                          categories=pd.Index(names)),
    })
    for c, col in enumerate(QUAT_COLUMNS):
        out[col] = q[..., c].ravel()
    for c, col in enumerate("xyz"):
        out[col] = pos[..., c].ravel()
    skeleton = Skeleton([{k: j[k] for k in ("name", "parent", "offset", "channels",
                                            "end_sites")} for j in joints])
    out.attrs.update(skeleton=skeleton, frame_time=dt, rate=1.0 / dt, n_frames=n_frames,
                     path=path)
    return out


# ---------------------------------------------------------------- writing
def _check_skeleton(skeleton):
    """The joints of a skeleton (Skeleton, or a sequence of joints) as dicts, checked."""
    if isinstance(skeleton, dict) and "joints" in skeleton:
        skeleton = skeleton["joints"]
    if not isinstance(skeleton, (Skeleton, list, tuple)) or not len(skeleton):
        raise ValueError("skeleton must be a Skeleton (read_bvh puts one in "
                         'attrs["skeleton"]) or a list of joints')
    seen = set()
    out = []
    for j in Skeleton(skeleton):
        name, parent = j.name, j.parent
        try:
            channels = [_CHANNELS[c.lower()] for c in j.channels]
        except KeyError as err:
            raise ValueError(f"skeleton joint {name!r}: unknown channel {err.args[0]!r}") from None
        if not name or any(ch in name for ch in "{}\n\r") or name != name.strip():
            raise ValueError(f"skeleton joint name {name!r} cannot be written in a BVH file")
        if name in seen:
            raise ValueError(f"skeleton joint {name!r} is named twice")
        if parent is not None and parent not in seen:
            raise ValueError(f"skeleton joint {name!r}: its parent {parent!r} is not an earlier "
                             "joint of the skeleton")
        if len(j.offset) != 3 or any(len(e) != 3 for e in j.end_sites):
            raise ValueError(f"skeleton joint {name!r}: an offset needs 3 numbers")
        if not np.all(np.isfinite(list(j.offset) + list(chain.from_iterable(j.end_sites)))):
            raise ValueError(f"skeleton joint {name!r}: its offset is not finite")
        if len(set(channels)) != len(channels):
            raise ValueError(f"skeleton joint {name!r} names a channel twice: {channels}")
        order = _rotation_order(channels)
        if order and sorted(order) != ["X", "Y", "Z"]:
            raise ValueError(
                f"skeleton joint {name!r} has rotation channels {order}: write_bvh writes any "
                "rotation, which needs three rotation channels, about X, Y and Z")
        seen.add(name)
        out.append({"name": name, "parent": parent, "offset": list(j.offset),
                    "channels": channels, "end_sites": [list(e) for e in j.end_sites]})
    return out


def _chain_skeleton(names, order, root, length):
    """A root (fixed, six channels) with every body as a joint of it, side by side."""
    rot = [f"{a}rotation" for a in order]
    joints = [{"name": root, "parent": None, "offset": [0.0, 0.0, 0.0],
               "channels": ["Xposition", "Yposition", "Zposition", *rot], "end_sites": []}]
    for k, b in enumerate(names):
        joints.append({"name": b, "parent": root, "offset": [float(k * length), length, 0.0],
                       "channels": list(rot), "end_sites": [[0.0, length, 0.0]]})
    return joints


def write_bvh(path, table, skeleton=None, *, body=None, time="time", order="ZXY", rate=None,
              length=10.0, precision=None):
    """Write local joint rotations as a BVH file.

    Parameters
    ----------
    path : str or os.PathLike
        The file to write (overwritten).
    table : pandas.DataFrame
        Long layout, one row per frame and joint: ``time``, ``qx, qy, qz,
        qw`` (the joint's rotation in its parent's frame, scalar last), a
        body column (``body`` or ``segment``; without one, the table is a
        single joint, e.g. :func:`joint_orientation` or one trial of a
        predicted trajectory) and optionally ``x, y, z`` (the joint's origin
        in its parent's frame, as :func:`read_bvh` gives them).
    skeleton : Skeleton, optional
        As :func:`read_bvh` puts in ``attrs["skeleton"]`` (or a list of
        joints, :class:`Skeleton` reads): every joint needs rows in ``table``, and each
        is written with its own channels (rotation channels in their stated
        order; position channels from ``x, y, z`` minus the offset, zero
        without those columns).  Default: ``table.attrs["skeleton"]`` when
        the table's bodies are its joints, else a minimal chain: a fixed
        root named ``attrs["parent"]`` (or ``"root"``) with every body a
        joint of it, at offset ``(k * length, length, 0)`` with an End Site
        ``length`` along its y axis, so that a predicted or simulated
        trajectory opens and plays in any BVH viewer.
    body : str, optional
        The column of joint names; default ``"body"``, else ``"segment"``.
    time : str, default "time"
        Frame times; they must be equally spaced and the same for every
        joint.
    order : str, default "ZXY"
        The rotation channel order of the minimal chain's joints
        (a permutation of ``"XYZ"``, intrinsic, as BVH defines it).
    rate : float, optional
        Frames per second; default ``1 / attrs["frame_time"]`` (as
        :func:`read_bvh` sets it), ``attrs["rate"]``, or the mean time step.
    length : float, default 10.0
        Segment length of the minimal chain, in the file's units.
    precision : int, optional
        Decimals written; default the shortest text that reads back to
        the same float (an exact round trip).

    Returns
    -------
    str
        The path written.

    Raises
    ------
    ValueError
        Naming the joint (and frame): missing columns, a NaN or infinite
        rotation, a zero-norm quaternion, joints with different times,
        unequal time steps, a skeleton joint without rows or a body not
        in the skeleton, a skeleton joint without three rotation channels.

    Notes
    -----
    Each rotation is written as Euler angles in degrees in the joint's
    channel order (:meth:`scipy.spatial.transform.Rotation.as_euler` with
    the intrinsic sequence), unwrapped over frames so that no angle jumps
    by 360 degrees; :func:`read_bvh` reads back the same rotations (to
    about 1e-15 rad).  At gimbal lock (the middle angle at +-90 degrees)
    the split between the first and third angle is arbitrary, the
    rotation is not.

    Examples
    --------
    >>> import pathlib, tempfile
    >>> from scipy.spatial.transform import Rotation
    >>> knee = pd.DataFrame({"time": [0.0, 0.01, 0.02]})
    >>> knee[["qx", "qy", "qz", "qw"]] = Rotation.from_rotvec(
    ...     [[0, 0, 0], [0.3, 0, 0], [0.6, 0, 0]]).as_quat()
    >>> knee.attrs.update(parent="femur", child="tibia")
    >>> p = write_bvh(pathlib.Path(tempfile.mkdtemp()) / "knee.bvh", knee, precision=4)
    >>> print(pathlib.Path(p).read_text())  # doctest: +NORMALIZE_WHITESPACE
    HIERARCHY
    ROOT femur
    {
      OFFSET 0.0000 0.0000 0.0000
      CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
      JOINT tibia
      {
        OFFSET 0.0000 10.0000 0.0000
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0.0000 10.0000 0.0000
        }
      }
    }
    MOTION
    Frames: 3
    Frame Time: 0.0100
    0.0000 0.0000 0.0000 0.0000 0.0000 0.0000 0.0000 0.0000 0.0000
    0.0000 0.0000 0.0000 0.0000 0.0000 0.0000 0.0000 17.1887 0.0000
    0.0000 0.0000 0.0000 0.0000 0.0000 0.0000 0.0000 34.3775 0.0000
    <BLANKLINE>
    >>> bool(np.allclose(read_bvh(p).query("body == 'tibia'")["qx"], knee["qx"], atol=1e-4))
    True
    """
    if not isinstance(table, pd.DataFrame):
        raise ValueError("table must be a pandas DataFrame: one row per frame and joint")
    if len(table) == 0:
        raise ValueError("the table has no rows: nothing to write")
    if body is None:
        body = next((c for c in ("body", "segment") if c in table.columns), None)
    elif body not in table.columns:
        raise ValueError(f"the table has no column {body!r} (body=)")
    need = [time, *QUAT_COLUMNS]
    absent = [c for c in need if c not in table.columns]
    if absent:
        raise ValueError(f"the table has no column {absent}; write_bvh needs {need} and a "
                         "body column (body or segment) for several joints")
    order = str(order).upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise ValueError(f"order must be a permutation of 'XYZ' (e.g. 'ZXY'); got {order!r}")
    if body is None:
        child = str(table.attrs.get("child", "child"))
        labels = np.full(len(table), child, dtype=object)
        names = [child]
    else:
        lab = table[body]
        if lab.isna().any():
            raise ValueError(f"column {body!r} is missing at rows "
                             f"{np.flatnonzero(lab.isna().to_numpy())[:10].tolist()}")
        labels = lab.astype(str).to_numpy()
        names = ([str(c) for c in lab.cat.categories if str(c) in set(labels)]
                 if isinstance(lab.dtype, pd.CategoricalDtype) else
                 [str(x) for x in pd.unique(labels)])
    if skeleton is None:
        attrs_sk = table.attrs.get("skeleton")
        if isinstance(attrs_sk, Skeleton) and body is not None and set(names) <= set(
                attrs_sk.names):
            skeleton = attrs_sk
    if skeleton is None:
        root = str(table.attrs.get("parent", "root"))
        if root in names:
            root = "root" if "root" not in names else "_root"
        joints = _chain_skeleton(names, order, root, float(length))
    else:
        joints = _check_skeleton(skeleton)
        known = {j["name"] for j in joints}
        extra = [b for b in names if b not in known]
        if extra:
            raise ValueError(f"bodies {extra} are not joints of the skeleton; its joints are "
                             f"{[j['name'] for j in joints][:20]}")
    code = pd.Index(names).get_indexer(labels)
    t = pd.to_numeric(table[time], errors="coerce").to_numpy(dtype=float)
    try:
        q = table[list(QUAT_COLUMNS)].to_numpy(dtype=float, na_value=np.nan)
    except (TypeError, ValueError):
        raise ValueError(f"the quaternion columns {list(QUAT_COLUMNS)} are not numeric") from None
    bad = ~(np.isfinite(t) & np.isfinite(q).all(axis=1))
    if bad.any():
        r = int(np.flatnonzero(bad)[0])
        raise ValueError(f"joint {names[code[r]]!r} has a NaN or infinite time or rotation at "
                         f"row {r} (time {float(t[r])!r}); fill or drop the gap first")
    norm = np.linalg.norm(q, axis=1)
    if np.any(norm == 0):
        r = int(np.flatnonzero(norm == 0)[0])
        raise ValueError(f"joint {names[code[r]]!r} has a zero-norm quaternion at row {r}")
    counts = np.bincount(code, minlength=len(names))
    n = int(counts[0])
    if np.any(counts != n):
        b = int(np.flatnonzero(counts != n)[0])
        raise ValueError(f"joint {names[b]!r} has {counts[b]} frames, joint {names[0]!r} {n}: "
                         "every joint of a BVH file needs the same frames")
    srt = np.lexsort((t, code))
    T = t[srt].reshape(len(names), n)
    Q = (q / norm[:, None])[srt].reshape(len(names), n, 4)
    if n > 1 and np.any(np.diff(T[0]) <= 0):
        raise ValueError(f"joint {names[0]!r} has repeated times")
    mism = np.flatnonzero(np.any(T != T[0], axis=1))
    if mism.size:
        raise ValueError(f"joint {names[int(mism[0])]!r} has other times than joint "
                         f"{names[0]!r}: every joint of a BVH file needs the same frames")
    if rate is None and table.attrs.get("frame_time") is not None:
        dt = float(table.attrs["frame_time"])
    elif rate is None and table.attrs.get("rate") is not None:
        dt = 1.0 / float(table.attrs["rate"])
    elif rate is None:
        if n < 2:
            raise ValueError("rate is needed for a single frame")
        dt = float(T[0][-1] - T[0][0]) / (n - 1)
    else:
        dt = 1.0 / float(rate)
    rate = 1.0 / dt
    if not (np.isfinite(dt) and dt > 0):
        raise ValueError(f"rate must be a positive number of frames per second; got {rate}")
    if n > 1:
        off = np.abs(np.diff(T[0]) - dt)
        if off.max() > 1e-6 * dt:
            i = int(np.argmax(off))
            raise ValueError(
                f"the frames are not equally spaced at {rate:g} Hz (between times {T[0][i]!r} "
                f"and {T[0][i + 1]!r}): a BVH file has one Frame Time; resample first"
            )
    pos = None
    if all(c in table.columns for c in "xyz"):
        pos = table[list("xyz")].to_numpy(dtype=float)[srt].reshape(len(names), n, 3)
    row = {b: k for k, b in enumerate(names)}
    missing = [j["name"] for j in joints if j["name"] not in row
               and skeleton is not None and (j["channels"])]
    if missing:
        raise ValueError(f"skeleton joints {missing[:10]} have no rows in the table "
                         f"(its bodies are {names[:20]})")
    columns = []
    for j in joints:  # the joints, not the frames
        k = row.get(j["name"])
        rot_order = _rotation_order(j["channels"])
        if k is not None and rot_order:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", UserWarning)  # gimbal lock: rotation exact
                eul = Rotation.from_quat(Q[k]).as_euler(rot_order, degrees=True)
            eul = np.unwrap(eul, period=360.0, axis=0)
        elif k is not None:
            if np.any(oq.angle(Q[k]) > 1e-9):
                raise ValueError(f"joint {j['name']!r} has no rotation channels but rotates")
        else:
            eul = np.zeros((n, 3))
        for ch in j["channels"]:
            if ch.endswith("rotation"):
                columns.append(eul[:, rot_order.index(ch[0])])
            else:
                a = "XYZ".index(ch[0])
                if k is not None and pos is not None:
                    columns.append(pos[k, :, a] - j["offset"][a])
                else:
                    columns.append(np.zeros(n))
    values = np.column_stack(columns) if columns else np.zeros((n, 0))
    if not np.all(np.isfinite(values)):
        c = int(np.flatnonzero(~np.isfinite(values).all(axis=0))[0])
        raise ValueError(f"channel {c} of the motion is not finite (x, y, z columns?)")
    out = ["HIERARCHY"]
    children = {}
    for j in joints:
        children.setdefault(j["parent"], []).append(j)

    def fmt(values):
        return format_numbers(values, precision, "f")  # digits after the point

    def emit(j, depth):
        pad = "  " * depth
        out.append(f"{pad}{'ROOT' if j['parent'] is None else 'JOINT'} {j['name']}")
        out.append(pad + "{")
        out.append(f"{pad}  OFFSET {' '.join(fmt(j['offset']))}")
        if j["channels"]:
            out.append(f"{pad}  CHANNELS {len(j['channels'])} {' '.join(j['channels'])}")
        for c in children.get(j["name"], []):
            emit(c, depth + 1)
        for s in j["end_sites"]:
            out.extend([f"{pad}  End Site", f"{pad}  {{",
                        f"{pad}    OFFSET {' '.join(fmt(s))}", f"{pad}  }}"])
        out.append(pad + "}")

    for j in children[None]:
        emit(j, 0)
    out += ["MOTION", f"Frames: {n}", f"Frame Time: {fmt([dt])[0]}"]
    flat = np.array(fmt(values.ravel()), dtype=object).reshape(values.shape)
    out += [" ".join(r) for r in flat]
    path = os.fspath(path)
    with open(path, "w", encoding="utf-8", newline="\n") as fh:
        fh.write("\n".join(out) + "\n")
    return path
