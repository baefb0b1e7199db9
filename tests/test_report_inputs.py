"""``orientreg report`` on the field's files: C3D ROTATION segments, OpenSim .sto, events.

The recordings are written here: a C3D ``ROTATION`` group by ezc3d (the c3d extra) and a
quaternion ``.sto`` by :func:`orientreg.io.write_sto`, both holding one known periodic
joint motion (8 cycles of 1 s at 50 Hz, the child turned about the parent's z axis).
"""

import re

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from orientreg import io
from orientreg.cli import main

RATE, PERIOD, N_CYCLES = 50.0, 1.0, 8


def joint_motion(seed=0):
    """Times, parent and child rotations: the child flexes in the parent by 0.5 sin(2 pi t)."""
    rng = np.random.default_rng(seed)
    t = np.arange(0, N_CYCLES * PERIOD + 0.5, 1 / RATE)
    amp = 0.5 + 0.05 * rng.standard_normal(N_CYCLES + 1)[(t // PERIOD).astype(int)]
    phase = t / PERIOD + 0.1 * np.sin(np.pi * t / 2)  # cycles of 0.86-1.19 s
    flex = amp * np.sin(2 * np.pi * phase)
    wobble = 0.1 * np.sin(4 * np.pi * t / PERIOD + 0.3) * (1 + 0.05 * rng.standard_normal(len(t)))
    parent = Rotation.from_rotvec(np.c_[0.1 * np.sin(0.3 * t), 0.05 * np.cos(0.2 * t), 0.2 + 0 * t])
    return t, parent, parent * Rotation.from_rotvec(np.c_[wobble, 0 * t, flex])


@pytest.fixture
def knee_c3d(tmp_path):
    ezc3d = pytest.importorskip("ezc3d")
    t, parent, child = joint_motion()
    n = len(t)
    M = np.zeros((n, 2, 4, 4))
    M[:, 0, :3, :3], M[:, 1, :3, :3] = parent.as_matrix(), child.as_matrix()
    M[..., 3, 3] = 1.0
    c = ezc3d.c3d()
    c["parameters"]["POINT"]["RATE"]["value"] = [RATE]
    c["parameters"]["POINT"]["LABELS"]["value"] = ("m0",)
    c["data"]["points"] = np.ones((4, 1, n))
    c["data"]["rotations"] = M.transpose(2, 3, 1, 0)
    c.add_parameter("ROTATION", "LABELS", ["r_thigh", "r_shank"])
    c.add_parameter("ROTATION", "USED", [2])
    path = tmp_path / "knee.c3d"
    c.write(str(path))
    return path


@pytest.fixture
def hip_sto(tmp_path):
    t, parent, child = joint_motion(seed=1)
    table = pd.concat([pd.DataFrame(r.as_quat(), columns=["qx", "qy", "qz", "qw"]).assign(time=t, body=b)
                       for b, r in (("pelvis_imu", parent), ("femur_r_imu", child))])
    return io.write_sto(tmp_path / "hip.sto", table.sort_values("time", kind="stable"), rate=RATE)


def events_csv(tmp_path, rows, name="events.csv"):
    path = tmp_path / name
    pd.DataFrame(rows).to_csv(path, index=False)
    return str(path)


def run(capsys, *args):
    code = main(["report", "--quiet", "--degrees", "2", "--n-points", "15", *args])
    cap = capsys.readouterr()
    return code, " ".join(cap.out.split()), " ".join(cap.err.split())


def test_c3d_rotation_segments(capsys, knee_c3d):
    code, out, err = run(capsys, "--c3d", str(knee_c3d), "--parent", "r_thigh", "--child", "r_shank")
    assert code == 0, err
    assert ("Relative orientation: the child r_shank (ROTATION segment) in the frame of the "
            "parent r_thigh (q_parent^-1 q_child), 50 Hz.") in out
    assert "7 complete cycle(s) found" in out and "none dropped; 7 kept" in out
    # cycles longer than --max-period are dropped and counted
    code, out, err = run(capsys, "--c3d", str(knee_c3d), "--parent", "r_thigh", "--child",
                         "r_shank", "--max-period", "1.0", "--cv", "none")
    assert code == 0, err
    m = re.search(r"(\d+) complete cycle\(s\) found .*dropped: (\d+) too long \(over "
                  r"--max-period 1 s\); (\d+) kept", out)
    assert m and int(m[1]) == 7 and int(m[2]) + int(m[3]) == 7 and int(m[2]) > 0, out
    assert "longer than max_period" in out  # the reader's warning, as a note
    assert "subject = a pair of consecutive trials" in out  # how trials were grouped
    assert "arm frame" not in out and "Preferred model: ~ 1 at d = 2" in out
    # cycles longer than --max-period are dropped, with the reason
    code, out, err = run(capsys, "--c3d", str(knee_c3d), "--parent", "r_thigh", "--child",
                         "r_shank", "--cut", "maxima", "--max-period", "0.5", "--cv", "none")
    assert code == 2 and "no complete cycle found" in err and "--prominence" in err
    # an unknown segment: the valid ones are listed
    code, out, err = run(capsys, "--c3d", str(knee_c3d), "--parent", "r_thigh", "--child", "l_shank")
    assert code == 2 and "no body 'l_shank'" in err and "r_shank" in err


def test_sto_with_events_and_their_bad_input(capsys, tmp_path, hip_sto):
    good = {"start": [0.5, 1.5, 2.5, 3.5, 4.5, 5.5], "end": [1.5, 2.5, 3.5, 4.5, 5.5, 6.5],
            "subject": ["a", "a", "b", "b", "c", "c"]}
    base = ["--sto", str(hip_sto), "--parent", "pelvis_imu", "--child", "femur_r_imu"]
    code, out, err = run(capsys, *base, "--events", events_csv(tmp_path, good))
    assert code == 0, err
    assert "the 6 rows of the events file" in out and "no automatic cutting" in out
    assert "femur_r_imu (body) in the frame of the parent pelvis_imu" in out
    assert "3 subjects" in out and "No subject is known" not in out
    bad = {
        "reversed": (dict(good, end=[1.5, 0.2, 3.5, 4.5, 5.5, 6.5]), "row"),
        "overlap": (dict(good, start=[0.5, 1.0, 2.5, 3.5, 4.5, 5.5]), "overlap"),
        "outside": (dict(good, end=[1.5, 2.5, 3.5, 4.5, 5.5, 60.0]), "row"),
    }
    for name, (rows, word) in bad.items():
        code, out, err = run(capsys, *base, "--events", events_csv(tmp_path, rows, f"{name}.csv"))
        assert code == 2 and err.count("error:") == 1 and word in err, (name, err)
    code, out, err = run(capsys, *base, "--events", events_csv(tmp_path, {"begin": [0.5], "end": [1.5]}))
    assert code == 2 and "no column 'start'" in err and "start,end" in err
    code, out, err = run(capsys, "--sto", str(hip_sto), "--parent", "pelvis", "--child", "femur_r_imu")
    assert code == 2 and "no body 'pelvis'" in err and "pelvis_imu" in err
    # cut options and events together: the events give the trials
    code, out, err = run(capsys, *base, "--events", events_csv(tmp_path, good), "--cut", "maxima")
    assert code == 2 and "--cut" in err and "do not apply" in err


def test_two_cycles_fall_back_to_in_sample_figures(capsys, tmp_path, hip_sto):
    """Two trials of one recording: no second held-out subject, so the report is in sample."""
    ev = events_csv(tmp_path, {"start": [0.5, 1.5], "end": [1.5, 2.5]})
    code, out, err = run(capsys, "--sto", str(hip_sto), "--parent", "pelvis_imu", "--child",
                         "femur_r_imu", "--events", ev)
    assert code == 0, err
    assert "leave one subject out cannot run" in out and "--cv" in out
    assert "Chosen on the in-sample figures" in out


def test_options_name_the_right_input(capsys, tmp_path, hip_sto, knee_c3d):
    code, out, err = run(capsys, "--data", str(hip_sto))
    assert code == 2 and "use --sto FILE.sto --parent BODY --child BODY" in err
    code, out, err = run(capsys, "--data", str(knee_c3d))
    assert code == 2 and "use --c3d FILE.c3d" in err
    code, out, err = run(capsys, "--prominence", "0.2")
    assert code == 2 and "--prominence apply to a recording: give --c3d or --sto" in err
    code, out, err = run(capsys, "--sto", str(hip_sto), "--parent", "pelvis_imu")
    assert code == 2 and "--sto needs --parent and --child" in err
    code, out, err = run(capsys, "--sto", str(hip_sto), "--c3d", str(knee_c3d), "--parent", "a",
                         "--child", "b")
    assert code == 2 and "not both" in err
    code, out, err = run(capsys, "--sto", str(hip_sto), "--parent", "pelvis_imu", "--child",
                         "femur_r_imu", "--min-period", "-1")
    assert code == 2 and "--min-period must be a positive number" in err
