"""Tests of orientreg.io.read_sto / write_sto (OpenSim quaternion storage files).

The reference file mirrors opensim-core's ``Applications/IK/test/quaternions_4_ik.sto``
(an OpenSense orientations file): a leading blank line, ``DataRate=100.000000``,
``DataType=Quaternion``, ``version=3``, ``OpenSimVersion=4.2``, ``endheader``, tab-separated
labels ``time`` and ``*_imu``, times printed ``417``, ``417.01``, cells ``w,x,y,z`` printed
with 16 significant digits.  Oracle for the scalar order: scipy ``Rotation`` on rotations
with a known axis and angle (``as_quat()`` is scalar last).
"""

from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from orientreg import io
from orientreg import quaternion as oq

BODIES = ["torso_imu", "pelvis_imu", "tibia_r_imu"]


def opensense_text(q_wxyz, times, bodies=BODIES):
    """The file as OpenSense writes it (q_wxyz: (n, m, 4), scalar first)."""
    lines = ["", "DataRate=100.000000", "DataType=Quaternion", "version=3",
             "OpenSimVersion=4.2", "endheader", "\t".join(["time", *bodies])]
    for t, row in zip(times, q_wxyz):
        lines.append("\t".join([f"{t:.16g}"] + [",".join(f"{v:.16g}" for v in c) for c in row]))
    return "\n".join(lines) + "\n"


@pytest.fixture
def reference(tmp_path):
    rng = np.random.default_rng(4)
    R = Rotation.random(5 * len(BODIES), random_state=rng)
    xyzw = R.as_quat().reshape(5, len(BODIES), 4)
    times = 417 + np.arange(5) / 100
    path = tmp_path / "MT_orientations.sto"
    path.write_text(opensense_text(xyzw[..., [3, 0, 1, 2]], times))
    return path, xyzw, times


class TestRead:
    def test_reference_file(self, reference):
        path, xyzw, times = reference
        f = io.read_sto(path)
        assert list(f.columns) == ["time", "body", "qx", "qy", "qz", "qw"]
        assert list(f["body"].cat.categories) == BODIES
        assert f["body"].iloc[:3].tolist() == BODIES  # frame-major, like read_c3d
        expect_t = np.repeat([float(f"{t:.16g}") for t in times], len(BODIES))
        np.testing.assert_array_equal(f["time"], expect_t)
        expect = np.array([[float(f"{v:.16g}") for v in c] for c in xyzw.reshape(-1, 4)])
        np.testing.assert_array_equal(f[["qx", "qy", "qz", "qw"]].to_numpy(), expect)
        assert f.attrs["rate"] == 100.0 and f.attrs["bodies"] == BODIES
        assert f.attrs["header"] == {"DataRate": "100.000000", "DataType": "Quaternion",
                                     "version": "3", "OpenSimVersion": "4.2"}

    def test_scalar_first_in_the_file(self, tmp_path):
        # 90 degrees about +z: file cell w,x,y,z = cos 45, 0, 0, sin 45
        c = float(np.cos(np.pi / 4))
        path = tmp_path / "z90.sto"
        path.write_text(f"DataType=Quaternion\nendheader\ntime\thand\n0\t{c!r},0,0,{c!r}\n"
                        f"1\t0,1,0,0\n")
        f = io.read_sto(path)
        q = f[["qx", "qy", "qz", "qw"]].to_numpy()
        R = Rotation.from_quat(q)  # scipy: scalar last
        np.testing.assert_allclose(R[0].as_rotvec(), [0, 0, np.pi / 2], atol=1e-15)
        np.testing.assert_allclose(R[1].as_rotvec(), [np.pi, 0, 0], atol=1e-15)

    def test_to_trajectories(self, reference):
        from orientreg import TrajectorySet

        ts = TrajectorySet.from_frame(io.read_sto(reference[0]), trial="body")
        assert ts.n_frames.tolist() == [5, 5, 5] and list(ts.trials.index) == BODIES

    @pytest.mark.parametrize(
        "text, match",
        [
            ("DataType=Quaternion\ntime\ta\n0\t1,0,0,0\n", "endheader line missing"),
            ("DataType=Vec3\nendheader\ntime\ta\n0\t1,0,0\n", "DataType=Vec3"),
            ("endheader\nt\ta\n0\t1,0,0,0\n", "line 2: the first column is 't'"),
            ("endheader\ntime\ta\ta\n0\t1,0,0,0\t1,0,0,0\n", "line 2: column label 'a'"),
            ("endheader\ntime\ta\tb\n0\t1,0,0,0\n", "line 3: 2 tab-separated cells"),
            ("endheader\ntime\ta\tb\n0\t1,0,0,0\t1,0,0\n", "line 3, column 'b': '1,0,0'"),
            ("x=1\nendheader\ntime\ta\n0\t1,0,0,0\n0.1\t1,0,zero,0\n", "line 5, column 'a'"),
            ("endheader\ntime\ta\nabc\t1,0,0,0\n", "line 3, column 'time'"),
            ("DataRate=fast\nendheader\ntime\ta\n", "DataRate='fast'"),
        ],
    )
    def test_bad_files_name_line_and_column(self, tmp_path, text, match):
        path = tmp_path / "bad.sto"
        path.write_text(text)
        with pytest.raises(ValueError, match=match):
            io.read_sto(path)

    def test_missing_file(self, tmp_path):
        with pytest.raises(FileNotFoundError):
            io.read_sto(tmp_path / "none.sto")


class TestWrite:
    def test_round_trip_exact(self, reference, tmp_path):
        f = io.read_sto(reference[0])
        out = io.write_sto(f, tmp_path / "again.sto")
        g = io.read_sto(out)
        pd.testing.assert_frame_equal(f, g)
        assert g.attrs["header"]["OpenSimVersion"] == "4.2"  # kept from the file read

    def test_round_trip_to_printed_precision(self, tmp_path):
        rng = np.random.default_rng(7)
        q = Rotation.random(12, random_state=rng).as_quat()
        f = pd.DataFrame({"time": np.repeat(np.arange(4) / 60, 3),
                          "body": np.tile(["a", "b", "c"], 4),
                          "qx": q[:, 0], "qy": q[:, 1], "qz": q[:, 2], "qw": q[:, 3]})
        g = io.read_sto(io.write_sto(f, tmp_path / "p8.sto", precision=8))
        np.testing.assert_array_equal(
            g[["qx", "qy", "qz", "qw"]].to_numpy(),
            np.vectorize(lambda v: float(f"{v:.8g}"))(q))
        assert g.attrs["rate"] == pytest.approx(60.0, abs=1e-6)

    def test_scalar_order_against_scipy(self, tmp_path):
        axis = np.array([1.0, 2.0, 2.0]) / 3.0
        angle = 0.7
        q = Rotation.from_rotvec(angle * axis).as_quat()  # x, y, z, w
        f = pd.DataFrame({"time": [0.0, 0.5], "body": "radius_r_imu",
                          "qx": q[0], "qy": q[1], "qz": q[2], "qw": q[3]})
        path = io.write_sto(f, tmp_path / "axis.sto")
        row = Path(path).read_text().splitlines()[-1].split("\t")
        w, x, y, z = map(float, row[1].split(","))
        assert w == np.cos(angle / 2) == q[3]
        np.testing.assert_array_equal([x, y, z], np.sin(angle / 2) * axis)
        np.testing.assert_allclose([x, y, z], np.sin(angle / 2) * axis, rtol=0, atol=1e-16)

    def test_predicted_trajectories_and_sets(self, tmp_path):
        from orientreg import TrajectorySet

        q = oq.expmap(np.linspace(0, 1, 10)[:, None] * [[0, 0.5, 0]])
        ts = TrajectorySet(np.concatenate([q, q[::-1]]), np.tile(np.arange(10) / 25, 2), [0, 10, 20])
        frame = ts.to_frame()  # column "trial", as a predictor's trajectory frame
        for obj in (frame, ts):
            g = io.read_sto(io.write_sto(obj, tmp_path / "pred.sto"))
            assert g.attrs["bodies"] == ["0", "1"] and g.attrs["rate"] == pytest.approx(25.0)
            np.testing.assert_array_equal(
                g[["qx", "qy", "qz", "qw"]].to_numpy().reshape(10, 2, 4).transpose(1, 0, 2),
                ts.quat.reshape(2, 10, 4))

    def test_bad_frames(self, tmp_path):
        good = pd.DataFrame({"time": [0.0, 0.1, 0.0], "body": ["a", "a", "b"],
                             "qx": 0.0, "qy": 0.0, "qz": 0.0, "qw": 1.0})
        with pytest.raises(ValueError, match="body 'b' has 1 frames"):
            io.write_sto(good, tmp_path / "x.sto")
        bad = good.iloc[:2].assign(qx=[0.0, np.nan])
        with pytest.raises(ValueError, match="row 1 .body 'a'. has a NaN"):
            io.write_sto(bad, tmp_path / "x.sto")
        with pytest.raises(ValueError, match="no column \\['qw'\\]"):
            io.write_sto(good.drop(columns="qw"), tmp_path / "x.sto")
        with pytest.raises(ValueError, match="other times"):
            io.write_sto(pd.concat([good.iloc[:2], good.iloc[:2].assign(body="b", time=[0, .2])]),
                         tmp_path / "x.sto")
        with pytest.raises(ValueError, match="holds a tab"):
            io.write_sto(good.iloc[:2].assign(body="a,b"), tmp_path / "x.sto")
