"""Tests of orientreg.cycles: cluster orientations, gaps, and cycle segmentation.

Oracles from outside the module: scipy.spatial.transform (Rotation, Slerp),
synthetic periodic recordings whose cut frames are known in closed form, and
scipy.signal.find_peaks called directly.  The shared wheelchair recording is
checked for the properties its README states.
"""

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy.signal import find_peaks
from scipy.spatial.transform import Rotation, Slerp

from orientreg import cycles
from orientreg import quaternion as oq
from orientreg.io import GapWarning

QUAT = ["qx", "qy", "qz", "qw"]


# ---------------------------------------------------------------- synthetic data
RATE, PERIOD, AMP = 100.0, 0.5, 2.0  # Hz, s, rad (about 115 degrees)


def swing(t, phase=0.0):
    """Rotation angle of the synthetic swing: A ((1 - cos)/2)^2, peaks at t = T/2 + kT."""
    return AMP * (0.5 * (1 - np.cos(2 * np.pi * (t - phase) / PERIOD))) ** 2


def periodic_recording(seconds=5.0, phase=0.0, seed=0):
    """Orientations q0 * expmap(u * swing(t)); the angle from the farther extreme
    (theta = A, since the mean sits at 3A/8) has minima at t = T/2 + kT + phase."""
    rng = np.random.default_rng(seed)
    t = np.arange(int(round(seconds * RATE)) + 1) / RATE
    u = rng.normal(size=3)
    u /= np.linalg.norm(u)
    q0 = Rotation.random(random_state=seed)
    rot = q0 * Rotation.from_rotvec(np.outer(swing(t, phase), u))
    frame = pd.DataFrame(rot.as_quat(), columns=QUAT)
    frame.insert(0, "time", t)
    frame.insert(0, "frame", np.arange(len(t)))
    return frame


def known_cuts(n_frames, phase_frames=0):
    per = int(PERIOD * RATE)
    return np.arange(per // 2 + phase_frames, n_frames, per)


class TestFindCuts:
    def test_minima_of_a_cosine_with_wiggles(self):
        t = np.arange(0, 3, 0.01)
        sig = np.cos(2 * np.pi * t) + 0.3 * np.cos(10 * np.pi * t)
        np.testing.assert_array_equal(cycles.find_cuts(sig), [50, 150, 250])
        # the wiggles are minima too, below the default prominence
        assert len(find_peaks(-sig)[0]) > 3
        np.testing.assert_array_equal(cycles.find_cuts(sig, cut="maxima"), [100, 200])

    def test_settable_rule(self):
        t = np.arange(0, 3, 0.01)
        sig = np.cos(2 * np.pi * t) + 0.3 * np.cos(10 * np.pi * t)
        oracle, _ = find_peaks(-sig, prominence=0.01, distance=5)
        np.testing.assert_array_equal(cycles.find_cuts(sig, prominence=0.01, min_distance=5), oracle)

    def test_both_alternates_against_loop(self):
        rng = np.random.default_rng(7)
        x = np.cumsum(rng.normal(size=400))
        lows, _ = find_peaks(-x, prominence=3.0)
        highs, _ = find_peaks(x, prominence=3.0)
        merged = sorted([(i, "low") for i in lows] + [(i, "high") for i in highs])
        oracle = []  # plain loop: of consecutive cuts of one kind keep the most extreme
        for i, kind in merged:
            if oracle and oracle[-1][1] == kind:
                j = oracle[-1][0]
                if (kind == "low" and x[i] < x[j]) or (kind == "high" and x[i] > x[j]):
                    oracle[-1] = (i, kind)
            else:
                oracle.append((i, kind))
        got = cycles.find_cuts(x, cut="both", prominence=3.0)
        np.testing.assert_array_equal(got, [i for i, _ in oracle])
        kinds = np.sign(np.diff(x[got]))
        assert (kinds[1:] == -kinds[:-1]).all()

    def test_bad_signal(self):
        with pytest.raises(ValueError, match="not finite at frames \\[2\\]"):
            cycles.find_cuts([1.0, 0.0, np.nan, 1.0])
        with pytest.raises(ValueError, match="cut must be"):
            cycles.find_cuts([1.0, 0.0, 1.0], cut="zero")
        assert len(cycles.find_cuts(np.ones(10))) == 0


class TestSegmentCycles:
    def test_known_cut_points(self):
        rec = periodic_recording()
        cuts = known_cuts(len(rec))
        ts = cycles.segment_cycles(rec)
        tab = ts.trials
        assert len(ts) == len(cuts) - 1 == 9
        np.testing.assert_array_equal(tab["start_frame"], cuts[:-1])
        np.testing.assert_array_equal(tab["end_frame"], cuts[1:])
        np.testing.assert_allclose(tab["start"], cuts[:-1] / RATE, rtol=0, atol=1e-12)
        np.testing.assert_allclose(tab["end"], cuts[1:] / RATE, rtol=0, atol=1e-12)
        assert tab["cycle"].tolist() == list(range(1, 10))
        np.testing.assert_array_equal(ts.n_frames, np.diff(cuts) + 1)
        # trial k holds the recording's frames cut_k .. cut_{k+1}, clock time kept
        q = rec[QUAT].to_numpy()
        rows = np.concatenate([np.arange(a, b + 1) for a, b in zip(cuts[:-1], cuts[1:])])
        np.testing.assert_allclose(np.abs(np.sum(ts.quat * q[rows], axis=1)), 1.0, atol=1e-12)
        np.testing.assert_allclose(ts.time, rows / RATE, rtol=0, atol=1e-12)

    def test_half_cycles(self):
        rec = periodic_recording()
        ts = cycles.segment_cycles(rec, cut="both")
        tab = ts.trials
        # the recording starts at an extreme: frames 0-25 are a complete half cycle, kept
        np.testing.assert_array_equal(tab["start_frame"], np.arange(0, 475, 25))
        assert tab["phase"].tolist() == ["fall"] + ["rise", "fall"] * 9

    def test_first_half_cycle_kept_only_when_complete(self):
        # starting mid-swing: the frames before the first cut are not a half cycle
        rec = periodic_recording(phase=0.1)
        tab = cycles.segment_cycles(rec, cut="both").trials
        first_cut = cycles.find_cuts(cycles.cut_signal(rec[QUAT].to_numpy())[0], cut="both")[0]
        assert tab["start_frame"].iloc[0] == first_cut > 0
        # without cut="both" the stretch before the first cut is never a cycle
        full = cycles.segment_cycles(periodic_recording())
        assert full.trials["start_frame"].iloc[0] == 25

    def test_max_period_drops_long_cycles(self):
        # cycles of 1 s, one of 3 s (a slow swing), then 1 s again; angle from the identity
        lengths = [1.0, 1.0, 3.0, 1.0, 1.0]
        edges = np.concatenate([[0.0], np.cumsum(lengths)])
        t = np.round(np.arange(0, edges[-1] + 1e-9, 0.02), 10)
        k = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, len(lengths) - 1)
        phi = 2 * np.pi * (k + (t - edges[k]) / np.asarray(lengths)[k])
        rec = pd.DataFrame(oq.expmap(np.outer(0.5 * (1 - np.cos(phi)), [0, 0, 1.0])),
                           columns=QUAT).assign(time=t)
        ts = cycles.segment_cycles(rec, reference=[0, 0, 0, 1.0])
        np.testing.assert_allclose(ts.trials["start"], edges[1:-2], atol=1e-9)
        with pytest.warns(UserWarning, match=r"1 cycles longer than max_period = 2 s dropped "
                                             r"\(2-5 s\)"):
            short = cycles.segment_cycles(rec, reference=[0, 0, 0, 1.0], max_period=2.0)
        np.testing.assert_allclose(short.trials["start"], [1.0, 5.0], atol=1e-9)
        assert short.trials["cycle"].tolist() == [1, 2]

    def test_sides_as_groups(self):
        left = periodic_recording(seed=1).assign(side="L")
        right = periodic_recording(phase=0.1, seed=2).assign(side="R")
        ts = cycles.segment_cycles(pd.concat([right, left], ignore_index=True), by="side")
        tab = ts.trials
        assert tab.index[0] == "L-01" and tab["side"].tolist().count("R") == tab["side"].tolist().count("L")
        r = tab[tab.side == "R"]
        np.testing.assert_array_equal(r["start_frame"], known_cuts(501, 10)[:-1])
        assert list(tab.columns) == ["side", "cycle", "start", "end", "start_frame", "end_frame",
                                     "n_filled"]

    def test_long_gap_splits_and_drops_with_warning(self):
        rec = periodic_recording()
        rec.loc[200:209, QUAT] = np.nan  # inside the cycle 175..225
        before = rec.copy()
        with pytest.warns(GapWarning, match="frames 200-209"):
            ts = cycles.segment_cycles(rec)
        pd.testing.assert_frame_equal(rec, before)
        starts = ts.trials["start_frame"].tolist()
        assert 175 not in starts and len(ts) == 8
        assert starts == [25, 75, 125, 225, 275, 325, 375, 425]
        assert np.isfinite(ts.quat).all()
        with pytest.raises(ValueError, match="frames 200-209"):
            cycles.segment_cycles(rec, on_gap="raise")

    def test_missing_rows_are_a_gap(self):
        rec = periodic_recording().drop(index=range(300, 304))
        with pytest.warns(GapWarning, match="frames 300-303"):
            ts = cycles.segment_cycles(rec)
        assert 275 not in ts.trials["start_frame"].tolist()

    def test_cut_on_a_given_signal_and_min_period(self):
        rec = periodic_recording()
        rec["wrist_z"] = np.cos(2 * np.pi * rec["time"] / PERIOD)
        ts = cycles.segment_cycles(rec, signal="wrist_z")
        np.testing.assert_array_equal(ts.trials["start_frame"], known_cuts(501)[:-1])
        oracle, _ = find_peaks(-rec["wrist_z"].to_numpy(), prominence=1.0, distance=80)
        ts2 = cycles.segment_cycles(rec, signal="wrist_z", min_period=0.8)
        np.testing.assert_array_equal(ts2.trials["start_frame"], oracle[:-1])

    def test_reference_orientation(self):
        rec = periodic_recording()
        q = rec[QUAT].to_numpy()
        # reference at the other extreme (theta = 0): cuts move by half a period
        ts = cycles.segment_cycles(rec, reference=q[0])
        np.testing.assert_array_equal(ts.trials["start_frame"], np.arange(50, 500, 50)[:-1])
        both = pd.concat([rec.assign(side="L"), rec.assign(side="R")], ignore_index=True)
        ts = cycles.segment_cycles(both, by="side", reference={"L": q[0], "R": q[25]})
        np.testing.assert_array_equal(ts.trials["start_frame"],
                                      np.r_[np.arange(50, 450, 50), known_cuts(501)[:-1]])
        with pytest.raises(ValueError, match="no entry for side = 'R'"):
            cycles.segment_cycles(both, by="side", reference={"L": q[0]})

    def test_bad_input(self):
        rec = periodic_recording()
        with pytest.raises(ValueError, match="no column \\['qw'\\]"):
            cycles.segment_cycles(rec.drop(columns="qw"))
        with pytest.raises(ValueError, match="strictly increasing"):
            cycles.segment_cycles(rec.assign(time=0.0), frame=None)
        with pytest.raises(ValueError, match="no complete cycle"):
            cycles.segment_cycles(rec.iloc[:40])
        with pytest.raises(ValueError, match="column 'side' is missing at rows \\[3\\]"):
            cycles.segment_cycles(rec.assign(side=["L"] * 3 + [None] + ["L"] * (len(rec) - 4)),
                                  by="side")
        with pytest.raises(ValueError, match="zero-norm quaternions at frames \\[7\\]"):
            cycles.segment_cycles(rec.assign(qw=np.where(rec.frame == 7, 0.0, rec.qw),
                                             qx=np.where(rec.frame == 7, 0.0, rec.qx),
                                             qy=np.where(rec.frame == 7, 0.0, rec.qy),
                                             qz=np.where(rec.frame == 7, 0.0, rec.qz)))
        with pytest.raises(ValueError, match="on_gap"):
            cycles.segment_cycles(rec, on_gap="split")


# ---------------------------------------------------------------- clusters
def cluster_markers(n=250, seed=3):
    """Parent and child clusters whose template frames are the identity, so that
    the cluster frame is the segment rotation itself."""
    rng = np.random.default_rng(seed)
    t = np.arange(n) / RATE
    Rp = Rotation.from_rotvec(np.cumsum(rng.normal(scale=0.05, size=(n, 3)), axis=0))
    Rc = Rp * Rotation.from_rotvec(np.outer(np.sin(2 * np.pi * t), [0.3, 1.2, -0.4]))
    template = np.array([[0, 0, 0], [0.1, 0, 0], [0, 0.05, 0]])
    rows = []
    for name, R, origin in (("P", Rp, [0, 0, 1.0]), ("C", Rc, [0.3, 0, 1.0])):
        pts = np.einsum("fij,mj->fmi", R.as_matrix(), template) + origin
        for m in range(3):
            rows.append(pd.DataFrame({"frame": np.arange(n), "time": t, "marker": f"{name}{m + 1}",
                                      "x": pts[:, m, 0], "y": pts[:, m, 1], "z": pts[:, m, 2]}))
    return pd.concat(rows, ignore_index=True), Rp, Rc, t


class TestClusterOrientation:
    def test_against_scipy_with_gaps(self):
        mk, Rp, Rc, t = cluster_markers()
        short, long_ = [10, 11], list(range(30, 40))
        hole = (mk.marker == "C2") & mk.frame.isin(short + long_)
        mk.loc[hole, ["x", "y", "z"]] = np.nan
        out = cycles.cluster_orientation(mk, ["P1", "P2", "P3"], ["C1", "C2", "C3"], max_gap=5)
        q = out[QUAT].to_numpy()
        truth = (Rp.inv() * Rc).as_quat()
        seen = out.status.to_numpy() == "observed"
        np.testing.assert_allclose(np.abs(np.sum(q[seen] * truth[seen], axis=1)), 1.0, atol=1e-12)
        # the short gap is the slerp between its ends, at the frames' times
        oracle = Slerp(t[[9, 12]], Rotation.from_quat(truth[[9, 12]]))(t[short]).as_quat()
        np.testing.assert_allclose(np.abs(np.sum(q[short] * oracle, axis=1)), 1.0, atol=1e-12)
        assert (out.status.iloc[short] == "filled").all()
        assert (out.status.iloc[long_] == "missing").all() and np.isnan(q[long_]).all()
        ok = np.isfinite(q).all(axis=1)
        assert (np.sum(q[1:] * q[:-1], axis=1)[ok[1:] & ok[:-1]] > 0).all()  # continuous
        gaps = pd.DataFrame(out.attrs["gaps"])
        assert gaps[["start", "stop", "filled"]].values.tolist() == [[10, 11, True], [30, 39, False]]
        # and the long gap then splits the recording
        with pytest.warns(GapWarning, match="frames 30-39"):
            cycles.segment_cycles(out)

    def test_time_from_the_rate(self):
        mk, Rp, Rc, t = cluster_markers(n=20)
        mk = mk.drop(columns="time")
        mk.attrs["rate"] = RATE
        out = cycles.cluster_orientation(mk, ["P1", "P2", "P3"], ["C1", "C2", "C3"])
        np.testing.assert_allclose(out["time"], t, rtol=0, atol=1e-15)
        mk.attrs.clear()
        with pytest.raises(ValueError, match="no column 'time' and no attrs\\['rate'\\]"):
            cycles.cluster_orientation(mk, ["P1", "P2", "P3"], ["C1", "C2", "C3"])

    def test_bad_clusters(self):
        mk, *_ = cluster_markers(n=5)
        with pytest.raises(ValueError, match="exactly three"):
            cycles.cluster_orientation(mk, ["P1", "P2"], ["C1", "C2", "C3"])
        flat = mk.copy()
        flat.loc[flat.marker == "C3", ["x", "y", "z"]] = flat.loc[flat.marker == "C1", ["x", "y", "z"]].to_numpy()
        with pytest.raises(ValueError, match=r"degenerate child cluster .* at frames \[0, 1, 2, 3, 4\]"):
            cycles.cluster_orientation(flat, ["P1", "P2", "P3"], ["C1", "C2", "C3"])


# ---------------------------------------------------------------- the recording
SIDES = {s: ([f"Forearm{s}{i}" for i in (1, 2, 3)], [f"Glove{s}{i}" for i in (1, 2, 3)]) for s in "LR"}


@pytest.fixture(scope="module")
def recording(wheelchair_c3d):
    pytest.importorskip("ezc3d", reason='the C3D extra is not installed (pip install "orientreg[c3d]")')
    from orientreg.io import read_c3d

    return read_c3d(wheelchair_c3d, markers=[m for pc in SIDES.values() for g in pc for m in g])


@pytest.fixture(scope="module")
def orientations(recording):
    return pd.concat(
        [cycles.cluster_orientation(recording, *SIDES[s]).assign(side=s) for s in SIDES],
        ignore_index=True,
    )


class TestWheelchairRecording:
    def test_cluster_frames_orthonormal(self, recording):
        from orientreg.io import marker_array
        from orientreg.frames import cluster_frame

        pos, _ = marker_array(recording)
        ok = np.isfinite(pos).all(axis=(1, 2))
        for k in range(0, 12, 3):
            R = cluster_frame(pos[ok, k], pos[ok, k + 1], pos[ok, k + 2])
            err = np.abs(np.swapaxes(R, -1, -2) @ R - np.eye(3)).max()
            assert err < 1e-12
            np.testing.assert_allclose(np.linalg.det(R), 1.0, atol=1e-12)

    def test_relative_orientations_continuous_and_gap_free(self, orientations):
        for side, o in orientations.groupby("side"):
            q = o[QUAT].to_numpy()
            assert np.isfinite(q).all(), f"side {side}: unfilled gaps"
            assert (o.status == "filled").sum() > 0  # the README's few gaps, filled
            assert (np.sum(q[1:] * q[:-1], axis=1) > 0).all()
            assert np.degrees(oq.angle(q[1:], q[:-1])).max() < 90
            span = np.degrees(oq.angle(q, q[np.argmin(cycles.cut_signal(q)[0])]))
            assert 100 < span.max() < 150  # README: about 0 to 120 degrees per cycle

    def test_cycle_count(self, orientations):
        with warnings.catch_warnings():
            warnings.simplefilter("error", GapWarning)  # every gap here is short
            ts = cycles.segment_cycles(orientations, by="side")
        counts = ts.trials["side"].value_counts()
        assert set(counts.index) == {"L", "R"}
        assert all(15 <= c <= 23 for c in counts), counts.to_dict()
        dur = ts.trials["end"] - ts.trials["start"]
        assert dur.between(0.3, 0.8).all()  # push cycles of about half a second

    def test_pipeline_finite_on_every_cycle(self, orientations):
        ts = cycles.segment_cycles(orientations, by="side")
        sr = ts.slerp_residuals(n_points=50, speed="empirical")
        assert sr.tangent.shape == (len(ts), 50, 3) and np.isfinite(sr.tangent).all()
        assert np.isfinite(ts.beta_fit().to_numpy()).all()
