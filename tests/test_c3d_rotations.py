"""Tests of the C3D ROTATION group reader (read_c3d(..., rotations=True), io.rotation_frame).

Files are written by ezc3d 1.7 (which writes a ROTATION group: LABELS, USED, RATIO,
RATE, DATA_START); the oracle is scipy ``Rotation.from_matrix`` / ``as_quat`` on the
matrices written, at known rotation vectors.
"""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from orientreg import io
from orientreg import quaternion as oq

SEGMENTS = ["pelvis", "r_thigh"]


def poses(n_frames, seed=0):
    """Known rotation matrices (n_frames, 2, 3, 3) and origins."""
    rng = np.random.default_rng(seed)
    rv = np.cumsum(rng.normal(scale=0.05, size=(n_frames, 2, 3)), axis=0)
    R = Rotation.from_rotvec(rv.reshape(-1, 3)).as_matrix().reshape(n_frames, 2, 3, 3)
    p = rng.normal(size=(n_frames, 2, 3))
    return R, p


def as_ezc3d(R, p):
    """(4, 4, n_segments, n_frames), as ezc3d stores c3d["data"]["rotations"]."""
    n, m = R.shape[:2]
    M = np.zeros((n, m, 4, 4))
    M[..., :3, :3] = R
    M[..., :3, 3] = p
    M[..., 3, 3] = 1.0
    return M.transpose(2, 3, 1, 0)


def write(path, rot, labels=SEGMENTS, n_points=1, point_rate=50.0):
    ezc3d = pytest.importorskip("ezc3d")
    c = ezc3d.c3d()
    n_point_frames = rot.shape[3] // 2
    c["parameters"]["POINT"]["RATE"]["value"] = [point_rate]
    c["parameters"]["POINT"]["LABELS"]["value"] = tuple(f"m{i}" for i in range(n_points))
    c["data"]["points"] = np.ones((4, n_points, n_point_frames))
    c["data"]["rotations"] = rot
    c.add_parameter("ROTATION", "LABELS", list(labels))
    c.add_parameter("ROTATION", "USED", [rot.shape[2]])
    c.write(str(path))
    return path


@pytest.fixture
def recording(tmp_path):
    R, p = poses(20)
    rot = as_ezc3d(R, p)
    rot[:, :, 1, 4:7] = np.nan          # r_thigh not tracked in frames 4-6
    rot[:3, :3, 0, 10] = 2 * np.eye(3)  # frame 10 of the pelvis: not a rotation
    return write(tmp_path / "theia.c3d", rot), R, p


class TestReadC3DRotations:
    def test_against_scipy_with_rate_ratio(self, recording):
        path, R, p = recording
        markers, rot = io.read_c3d(path, rotations=True)
        assert markers.attrs["n_frames"] == 10 and rot.attrs["n_frames"] == 20
        assert rot.attrs["ratio"] == 2 and rot.attrs["rate"] == 100.0
        assert list(rot.columns) == ["frame", "time", "segment", "qx", "qy", "qz", "qw",
                                     "x", "y", "z"]
        # missing frames have no row; no NaN anywhere
        assert len(rot) == 2 * 20 - 3 - 1 and not rot.isna().any().any()
        thigh = rot[rot["segment"] == "r_thigh"]
        assert sorted(set(range(20)) - set(thigh["frame"])) == [4, 5, 6]
        assert 10 not in set(rot.loc[rot["segment"] == "pelvis", "frame"])
        np.testing.assert_array_equal(rot["time"], rot["frame"] / 100.0)
        # rotation frame 2k is at the time of point frame k
        np.testing.assert_array_equal(rot["time"][rot["frame"] == 8].iloc[0],
                                      markers["time"][markers["frame"] == 4].iloc[0])
        seg = rot["segment"].cat.codes.to_numpy()
        want = Rotation.from_matrix(R[rot["frame"], seg])
        got = rot[["qx", "qy", "qz", "qw"]].to_numpy()
        ang = (want.inv() * Rotation.from_quat(got)).magnitude()
        assert ang.max() < 1e-7  # the file stores single precision
        np.testing.assert_allclose(np.abs(np.sum(got * want.as_quat(), axis=1)), 1, atol=1e-12)
        np.testing.assert_allclose(rot[["x", "y", "z"]], p[rot["frame"], seg], atol=1e-6)
        gaps = {(g["segment"], g["start"], g["stop"], g["reason"]) for g in rot.attrs["gaps"]}
        assert gaps == {("r_thigh", 4, 6, "not tracked (NaN)"),
                        ("pelvis", 10, 10, "not a rotation matrix")}

    def test_known_axis_and_angle(self, tmp_path):
        R = Rotation.from_rotvec(np.outer(np.linspace(0, 1.2, 4), [0, 1, 0])).as_matrix()
        rot = as_ezc3d(np.stack([R, R], axis=1), np.zeros((4, 2, 3)))
        _, f = io.read_c3d(write(tmp_path / "y.c3d", rot), markers=[], rotations=True,
                           segments="r_thigh")
        q = f[["qx", "qy", "qz", "qw"]].to_numpy()
        np.testing.assert_allclose(np.abs(q[3]), [0, np.sin(0.6), 0, np.cos(0.6)], atol=1e-7)
        assert list(f["segment"].cat.categories) == ["r_thigh"]

    def test_trials_from_segments(self, recording):
        from orientreg import TrajectorySet

        _, rot = io.read_c3d(recording[0], rotations=True)
        ts = TrajectorySet.from_frame(rot, trial="segment")
        assert ts.n_frames.tolist() == [19, 17]

    def test_no_rotation_group(self, tmp_path):
        ezc3d = pytest.importorskip("ezc3d")
        c = ezc3d.c3d()
        c["parameters"]["POINT"]["RATE"]["value"] = [50.0]
        c["parameters"]["POINT"]["LABELS"]["value"] = ("a",)
        c["data"]["points"] = np.ones((4, 1, 5))
        c.write(str(tmp_path / "plain.c3d"))
        with pytest.raises(ValueError, match="has no ROTATION group"):
            io.read_c3d(tmp_path / "plain.c3d", rotations=True)
        assert len(io.read_c3d(tmp_path / "plain.c3d")) == 5


class TestRotationFrame:
    def test_arrays_in_the_ezc3d_shape(self):
        R, p = poses(6)
        rot = as_ezc3d(R, p)
        f = io.rotation_frame(rot, SEGMENTS, point_rate=30.0, ratio=3, segments=["r_thigh", "pelvis"])
        assert f["segment"].iloc[:2].tolist() == ["r_thigh", "pelvis"]
        np.testing.assert_allclose(f["time"].to_numpy()[::2], np.arange(6) / 90.0, rtol=0, atol=0)
        q = f[["qx", "qy", "qz", "qw"]].to_numpy().reshape(6, 2, 4)
        np.testing.assert_allclose(q[:, 0], oq.from_matrix(R[:, 1]), atol=1e-15)

    def test_all_missing_and_errors(self):
        rot = np.full((4, 4, 1, 3), np.nan)
        f = io.rotation_frame(rot, ["head"], point_rate=60)
        assert len(f) == 0 and f.attrs["gaps"][0]["length"] == 3
        with pytest.raises(ValueError, match="shape ezc3d gives"):
            io.rotation_frame(np.zeros((3, 3, 1, 2)), ["a"], 60)
        with pytest.raises(ValueError, match="2 labels for 1 segments"):
            io.rotation_frame(rot, ["a", "b"], 60)
        with pytest.raises(ValueError, match="no segment \\['knee'\\]"):
            io.rotation_frame(rot, ["head"], 60, segments=["knee"])
        with pytest.raises(ValueError, match="RATIO"):
            io.rotation_frame(rot, ["head"], 60, ratio=0)
