"""scipy Rotation interop: TrajectorySet.from_rotations / rotations, quaternion.to_rotations.

Oracle: ``Rotation.as_quat()`` (scalar last) and ``Rotation.from_rotvec`` on known axes.
"""

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from orientreg import TrajectorySet
from orientreg import quaternion as oq


def stacks(seed=0):
    rng = np.random.default_rng(seed)
    return [Rotation.random(n, random_state=rng) for n in (5, 3, 7)]


class TestFromRotations:
    def test_quaternions_are_as_quat(self):
        R = stacks()
        times = [np.arange(len(r)) / 50 for r in R]
        ts = TrajectorySet.from_rotations(R, times, trials=["x", "y", "z"])
        np.testing.assert_array_equal(ts.n_frames, [5, 3, 7])
        np.testing.assert_allclose(ts.quat, np.concatenate([r.as_quat() for r in R]),
                                   rtol=0, atol=1e-15)
        np.testing.assert_array_equal(ts.time, np.concatenate(times))
        for k, r in zip("xyz", R):
            back = ts.rotations(k)
            np.testing.assert_allclose(back.as_quat(), r.as_quat(), rtol=0, atol=1e-15)
            assert np.allclose((back.inv() * r).magnitude(), 0, atol=1e-12)

    def test_known_axis_scalar_last(self):
        R = Rotation.from_rotvec(np.outer([0.0, 0.5, 1.0], [0, 0, 1]))
        ts = TrajectorySet.from_rotations([R], np.array([0.0, 0.1, 0.2]))
        np.testing.assert_allclose(ts.quat[2], [0, 0, np.sin(0.5), np.cos(0.5)], atol=1e-16)

    def test_trial_table_and_shared_times(self):
        R = [Rotation.identity(4), Rotation.from_rotvec(np.outer(np.arange(4), [0.1, 0, 0]))]
        table = pd.DataFrame({"task": ["a", "b"]}, index=pd.Index([10, 20], name="trial"))
        ts = TrajectorySet.from_rotations(R, np.arange(4) / 10.0, trials=table)
        assert ts.trials.index.tolist() == [10, 20] and ts.trials["task"].tolist() == ["a", "b"]

    def test_bad_input_names_the_trial(self):
        R = stacks()
        with pytest.raises(ValueError, match="trial 'y': 3 rotations but times of shape \\(4,\\)"):
            TrajectorySet.from_rotations(R, [np.arange(5), np.arange(4), np.arange(7)],
                                         trials=["x", "y", "z"])
        with pytest.raises(ValueError, match="trial 1: expected a stack"):
            TrajectorySet.from_rotations([R[0], Rotation.identity()], [np.arange(5), [0.0]])
        with pytest.raises(ValueError, match="times gives 2 trials for 3"):
            TrajectorySet.from_rotations(R, [np.arange(5), np.arange(3)])
        with pytest.raises(ValueError, match="no trial 'w'"):
            TrajectorySet.from_rotations(R, [np.arange(len(r)) for r in R],
                                         trials=list("xyz")).rotations("w")


class TestToRotations:
    def test_predicted_array_shapes(self):
        rng = np.random.default_rng(3)
        q = Rotation.random(2 * 3 * 6, random_state=rng).as_quat().reshape(2, 3, 6, 4)
        R = oq.to_rotations(q)
        assert len(R) == 2 and len(R[0]) == 3 and len(R[1][2]) == 6
        np.testing.assert_allclose(R[1][2].as_quat(), q[1, 2], rtol=0, atol=1e-15)
        np.testing.assert_allclose(oq.to_rotations(q[0, 0]).as_quat(), q[0, 0], atol=1e-15)
        assert oq.to_rotations(q[0, 0, 0]).single

    def test_predict_trajectory_round_trip(self):
        from orientreg.results import _example_results

        res = _example_results()
        q = res.predict_trajectory(pd.DataFrame({"g": ["a", "b"]}), [0, 0, 0, 1.0],
                                   [0, 0.6, 0, 0.8], n_frames=11)
        R = oq.to_rotations(q)
        np.testing.assert_allclose(R[0][-1].as_rotvec(),
                                   Rotation.from_quat([0, 0.6, 0, 0.8]).as_rotvec(), atol=1e-12)
        ts = TrajectorySet.from_rotations(R, np.linspace(0, 1, 11))
        np.testing.assert_allclose(ts.quat, q.reshape(-1, 4) / np.linalg.norm(q, axis=-1).reshape(-1, 1),
                                   atol=1e-15)

    def test_bad(self):
        with pytest.raises(ValueError, match="shape"):
            oq.to_rotations(np.zeros((3, 3)))
        with pytest.raises(ValueError, match="NaN"):
            oq.to_rotations([0, 0, np.nan, 1])
