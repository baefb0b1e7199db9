"""read_bvh / write_bvh against the bvh package's parse, scipy's Euler angles and a real file.

``tests/data/makehuman_benchmark.bvh`` is MakeHuman's "Benchmark pose" (163 joints,
891 channels, positions on most joints, XYZ channel order, extreme rotations), from
https://github.com/makehumancommunity/makehuman (makehuman/data/poses/benchmark.bvh,
commit a8bc2d54ff0ac92e78ff71431b1023eda42bf482), released under CC0 1.0: see
``tests/data/makehuman_benchmark.meta`` and ``tests/data/LICENSE.makehuman-assets.md``.
"""

from itertools import permutations
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from hypothesis import given, settings, strategies as st
from scipy.spatial.transform import Rotation

from orientreg.io import joint_orientation, read_bvh, write_bvh

bvh = pytest.importorskip("bvh")

DATA = Path(__file__).parent / "data"
REAL = DATA / "makehuman_benchmark.bvh"
Q = ["qx", "qy", "qz", "qw"]


def _angle(a, b):
    return (Rotation.from_quat(a).inv() * Rotation.from_quat(b)).magnitude()


def test_real_file_against_the_bvh_package():
    f = read_bvh(REAL)
    ref = bvh.Bvh(REAL.read_text())
    nodes = ref.get_joints()  # one traversal: the package's lookups are quadratic
    names = [n.name for n in nodes]
    assert f["body"].cat.categories.tolist() == names and len(names) == 163
    assert f.attrs["n_frames"] == ref.nframes == 1
    assert f.attrs["frame_time"] == ref.frame_time
    joints = {j.name: j for j in f.attrs["skeleton"]}
    frame = [float(v) for v in ref.frames[0]]
    start = 0
    assert f["body"].astype(str).tolist() == names  # one frame: row k is joint k
    quat, xyz = f[Q].to_numpy(), f[["x", "y", "z"]].to_numpy()
    for k, node in enumerate(nodes):  # a plain loop over joints, scipy for the Euler angles
        name = node.name
        j = joints[name]
        assert j.parent == (None if node.parent is ref.root else node.parent.name)
        assert j.offset == tuple(float(v) for v in node["OFFSET"])
        chans = node["CHANNELS"][1:]
        assert list(j.channels) == chans
        vals = dict(zip(chans, frame[start:start + len(chans)]))
        start += len(chans)
        rot = [c for c in chans if c.endswith("rotation")]
        want = Rotation.from_euler("".join(c[0] for c in rot), [vals[c] for c in rot],
                                   degrees=True)
        assert _angle(quat[k], want.as_quat()) < 1e-14
        pos = np.array(j.offset) + [vals.get(f"{a}position", 0.0) for a in "XYZ"]
        np.testing.assert_allclose(xyz[k], pos, rtol=0, atol=1e-15)
    assert start == len(frame) == 891
    for name in ("root", "wrist.L", "toe5-3.R"):  # the package's own accessors agree
        chans = ref.joint_channels(name)
        assert ref.frame_joint_channels(0, name, chans) == [
            float(v) for v in ref.frames[0][ref.get_joint_channels_index(name):][:len(chans)]]


def test_real_file_round_trip():
    f = read_bvh(REAL)
    out = write_bvh(_tmp("real.bvh"), f)
    g = read_bvh(out)
    assert g.attrs["skeleton"] == f.attrs["skeleton"]
    assert g.attrs["frame_time"] == f.attrs["frame_time"]
    assert np.max(_angle(f[Q].to_numpy(), g[Q].to_numpy())) < 1e-9
    np.testing.assert_allclose(g[["x", "y", "z"]].to_numpy(), f[["x", "y", "z"]].to_numpy(),
                               rtol=0, atol=1e-12)
    # the bvh package reads our file too
    ref = bvh.Bvh(Path(out).read_text())
    assert ref.get_joints_names() == f["body"].cat.categories.tolist()


_TMP = {}


def _tmp(name):
    import tempfile

    d = _TMP.setdefault("d", Path(tempfile.mkdtemp()))
    return d / name


def _elementary(axis, deg):
    a = np.radians(deg)
    c, s = np.cos(a), np.sin(a)
    return {"X": np.array([[1, 0, 0], [0, c, -s], [0, s, c]]),
            "Y": np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]]),
            "Z": np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])}[axis]


def _two_joint_file(path, order, angles, frame_time=0.01):
    """A hand-written file: a fixed root and one joint with channels in ``order``."""
    chans = " ".join(f"{a}rotation" for a in order)
    lines = ["HIERARCHY", "ROOT hip", "{", "  OFFSET 0 0 0",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
             "  JOINT knee", "  {", "    OFFSET 0 -40 0", f"    CHANNELS 3 {chans}",
             "    End Site", "    {", "      OFFSET 0 -40 0", "    }", "  }", "}",
             "MOTION", f"Frames: {len(angles)}", f"Frame Time: {frame_time}"]
    lines += ["1 2 3 0 0 0 " + " ".join(repr(float(v)) for v in a) for a in angles]
    Path(path).write_text("\n".join(lines) + "\n")
    return path


@pytest.mark.parametrize("order", ["".join(p) for p in permutations("XYZ")])
def test_channel_order_is_intrinsic_as_bvh_defines(order):
    # R = R_first(a) R_second(b) R_third(c): a plain product of elementary rotations
    ang = np.array([[30.0, -50.0, 70.0], [170.0, 89.0, -120.0]])
    f = read_bvh(_two_joint_file(_tmp(f"order_{order}.bvh"), order, ang))
    knee = f[f["body"] == "knee"][Q].to_numpy()
    for k, a in enumerate(ang):
        M = _elementary(order[0], a[0]) @ _elementary(order[1], a[1]) @ _elementary(order[2], a[2])
        np.testing.assert_allclose(Rotation.from_quat(knee[k]).as_matrix(), M, atol=1e-14)
    hip = f[f["body"] == "hip"]
    np.testing.assert_array_equal(hip[["x", "y", "z"]].to_numpy(), [[1, 2, 3]] * 2)
    np.testing.assert_array_equal(f["time"].unique(), [0.0, 0.01])


@settings(max_examples=12, deadline=None)
@given(order=st.sampled_from(["".join(p) for p in permutations("XYZ")]),
       seed=st.integers(0, 2**32 - 1), lock=st.booleans())
def test_write_read_round_trip_within_1e_9_rad(order, seed, lock):
    rng = np.random.default_rng(seed)
    n = 7
    ang = rng.uniform(-180, 180, (n, 3))
    if lock:  # the middle angle at gimbal lock
        ang[:, 1] = rng.choice([-90.0, 90.0], n)
    path = _two_joint_file(_tmp(f"rt_{order}.bvh"), order, ang)
    f = read_bvh(path)
    out = write_bvh(_tmp(f"rt2_{order}.bvh"), f)
    g = read_bvh(out)
    assert np.max(_angle(f[Q].to_numpy(), g[Q].to_numpy())) < 1e-9
    assert g.attrs["skeleton"] == f.attrs["skeleton"]
    # the channels written are scipy's Euler angles of the rotation, in the joint's order
    ref = bvh.Bvh(Path(out).read_text())
    vals = np.array(ref.frames_joint_channels("knee", [f"{a}rotation" for a in order]))
    R = Rotation.from_euler(order, vals, degrees=True)
    assert np.max(_angle(R.as_quat(), f[f["body"] == "knee"][Q].to_numpy())) < 1e-9
    assert np.all(np.abs(np.diff(vals, axis=0)) <= 360)


def test_minimal_chain_for_a_joint_trajectory():
    t = np.arange(50) / 100.0
    table = pd.DataFrame({"time": t})
    table[Q] = Rotation.from_rotvec(np.outer(np.sin(2 * np.pi * t), [1.2, 0, 0])).as_quat()
    table.attrs.update(parent="femur", child="tibia")
    out = write_bvh(_tmp("chain.bvh"), table)
    ref = bvh.Bvh(Path(out).read_text())
    assert ref.get_joints_names() == ["femur", "tibia"]
    assert ref.nframes == 50 and ref.frame_time == 0.01
    assert len(ref.joint_channels("femur")) == 6  # viewers expect a six-channel root
    assert ref.joint_offset("tibia") == (0.0, 10.0, 0.0)
    f = read_bvh(out)
    tib = f[f["body"] == "tibia"]
    assert np.max(_angle(tib[Q].to_numpy(), table[Q].to_numpy())) < 1e-12
    np.testing.assert_allclose(tib["time"].to_numpy(), t, rtol=0, atol=1e-15)
    # and back to the joint: the root is fixed at the identity
    j = joint_orientation(f, "femur", "tibia")
    assert np.max(_angle(j[Q].to_numpy(), table[Q].to_numpy())) < 1e-12


def test_minimal_chain_several_bodies_side_by_side():
    t = np.arange(4) * 0.5
    rows = []
    for b in ("pelvis_imu", "femur_r_imu"):
        q = Rotation.from_rotvec(np.outer(t, [0, 0.3, 0])).as_quat()
        rows.append(pd.DataFrame(q, columns=Q).assign(time=t, body=b))
    table = pd.concat(rows, ignore_index=True)
    out = write_bvh(_tmp("two.bvh"), table, order="XYZ", length=2.0)
    ref = bvh.Bvh(Path(out).read_text())
    assert ref.get_joints_names() == ["root", "pelvis_imu", "femur_r_imu"]
    assert ref.joint_offset("femur_r_imu") == (2.0, 2.0, 0.0)
    assert ref.joint_channels("pelvis_imu") == ["Xrotation", "Yrotation", "Zrotation"]
    assert ref.frame_time == 0.5


def _write(name, text):
    p = _tmp(name)
    p.write_text(text)
    return p


GOOD = ("HIERARCHY\nROOT a\n{\n OFFSET 0 0 0\n CHANNELS 3 Zrotation Xrotation Yrotation\n"
        " JOINT b\n {\n  OFFSET 0 1 0\n  CHANNELS 3 Zrotation Xrotation Yrotation\n"
        "  End Site\n  {\n   OFFSET 0 1 0\n  }\n }\n}\nMOTION\nFrames: 2\nFrame Time: 0.1\n"
        "0 0 0 0 0 0\n1 2 3 4 5 6\n")


@pytest.mark.parametrize("edit, match", [
    (lambda s: s.replace("1 2 3 4 5 6\n", ""),
     "is truncated: Frames: states 2 frames, but 1 frame lines follow"),
    (lambda s: s.replace("CHANNELS 3 Zrotation Xrotation Yrotation\n JOINT",
                         "CHANNELS 3 Zrotation Xrotation\n JOINT"),
     "line 5: joint 'a' states CHANNELS 3 but names 2 channels"),
    (lambda s: s.replace("1 2 3 4 5 6", "1 2 3 4 5"),
     "line 20: 5 values, but the hierarchy has 6 channels"),
    (lambda s: s.replace("1 2 3 4 5 6", "1 2 3 4 x 6"),
     "line 20, joint 'b', channel Xrotation: 'x' is not a finite number"),
    (lambda s: s.replace("1 2 3 4 5 6", "1 2 nan 4 5 6"),
     "line 20, joint 'a', channel Yrotation: 'nan' is not a finite number"),
    (lambda s: s.replace("  CHANNELS 3 Zrotation Xrotation Yrotation",
                         "  CHANNELS 3 Zrotation Xrotation Wrotation"),
     "line 9: joint 'b': unknown channel 'Wrotation'"),
    (lambda s: s.replace("MOTION", "MOTON"), "has no MOTION line"),
    (lambda s: s.replace(" JOINT b\n {", " JOINT b\n"), r"line 8: expected '\{' to open joint 'b'"),
    (lambda s: s.replace(" OFFSET 0 0 0", " OFFSET 0 0"), "line 4: the OFFSET of joint 'a' needs 3"),
    (lambda s: s.replace("JOINT b", "JOINT a"), "line 6: joint name 'a' is used twice"),
    (lambda s: s.replace("Frame Time: 0.1", "Frame Time: 0"), "line 18: Frame Time: 0.0 is not"),
    (lambda s: s.replace("Frames: 2", "Frames: two"), "line 17: 'two' is not a whole number"),
    (lambda s: s + "7 8 9 1 2 3\n", "line 21: more frame lines than the 2"),
    (lambda s: s.replace("HIERARCHY", "HIERARCH"), "is not a BVH file"),
    (lambda s: s.replace("  }\n }\n}\nMOTION", "  }\n }\nMOTION"),
     r"the hierarchy ends before the '\}' closing joint 'a'"),
])
def test_read_bvh_bad_input(edit, match):
    read_bvh(_write("good.bvh", GOOD))  # the unedited file reads
    with pytest.raises(ValueError, match=match):
        read_bvh(_write("bad.bvh", edit(GOOD)))


def test_read_bvh_missing_file():
    with pytest.raises(FileNotFoundError):
        read_bvh(_tmp("nowhere.bvh"))


def test_write_bvh_bad_input():
    f = read_bvh(_write("good.bvh", GOOD))
    before = f.copy()
    nan = f.copy()
    nan.loc[3, "qx"] = np.nan
    with pytest.raises(ValueError, match=r"joint 'b' has a NaN or infinite time or rotation at "
                                         r"row 3 \(time 0.1\)"):
        write_bvh(_tmp("w.bvh"), nan)
    uneven = f.copy()
    uneven["time"] = uneven["frame"] * 0.1
    three = pd.concat([uneven, uneven[uneven["frame"] == 1].assign(frame=2, time=0.35)],
                      ignore_index=True)
    with pytest.raises(ValueError, match="not equally spaced at 10 Hz"):
        write_bvh(_tmp("w.bvh"), three, rate=10)
    with pytest.raises(ValueError, match=r"joint 'b' has 2 frames, joint 'a' 1"):
        write_bvh(_tmp("w.bvh"), f.drop(index=0))
    sk = [j._asdict() for j in f.attrs["skeleton"]]
    sk[1]["channels"] = ["Zrotation", "Xrotation"]
    with pytest.raises(ValueError, match="skeleton joint 'b' has rotation channels ZX"):
        write_bvh(_tmp("w.bvh"), f, skeleton=sk)
    with pytest.raises(ValueError, match=r"bodies \['c'\] are not joints of the skeleton"):
        write_bvh(_tmp("w.bvh"), f.assign(body=f["body"].astype(str).replace("b", "c")),
                  skeleton=f.attrs["skeleton"])
    with pytest.raises(ValueError, match="order must be a permutation"):
        write_bvh(_tmp("w.bvh"), f, order="ZZX")
    with pytest.raises(ValueError, match=r"no column \['qw'\]"):
        write_bvh(_tmp("w.bvh"), f.drop(columns="qw"))
    with pytest.raises(ValueError, match="the table has no rows: nothing to write"):
        write_bvh(_tmp("w.bvh"), f.iloc[:0])
    pd.testing.assert_frame_equal(f, before)
