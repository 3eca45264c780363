"""Run the peer, FIGAROH (https://github.com/thanhndv212/figaroh), on benchmark_peer.py's data.

``run(nominal, truth, marker, X, mset, full_pose) -> (model_error_mm, time_s)`` is called once per
seed by ``scripts/benchmark_peer.py --peer``. FIGAROH is driven through its public calibration
API, the way its examples (UR10, TIAGo) do it:

* the UR10 URDF (``pincal.robot_urdf_path("ur10")``) is loaded with ``figaroh.tools.load_robot``;
* a unified YAML config is written to a temporary directory: ``calibration_level: full_params``
  (a 6-parameter placement error on every joint), ``base_frame: universe``, ``tool_frame: tool0``,
  one marker measuring ``[x, y, z]`` (position) or ``[x, y, z, roll, pitch, yaw]`` (full pose),
  default outlier threshold, and ``estimation: {method: excitation, excitation_k: .inf}`` (see
  below);
* our joint values and tracker-frame measurements are written to the CSV layout it reads
  (``x1, y1, z1[, phix1, phiy1, phiz1]`` and one column per joint);
* ``known_baseframe = known_tipframe = False`` (as in its examples): the tracker-from-base
  transform (``base_*``, 6) and the marker (``pEE*_1``, 3, plus ``phiEE*_1``, 3, in full pose) are
  estimated with the kinematic parameters;
* ``initialize()`` loads the data and selects the parameters: with ``method: excitation`` FIGAROH
  starts from every joint parameter (6 per joint, 36) plus the frames and drops the exact
  dependencies of its measurement Jacobian on the measured postures (frames always kept);
  ``excitation_k: .inf`` turns off its further removal of weakly excited parameters, so every
  identifiable parameter is estimated (27 position-only, 30 full pose), as pincal does. FIGAROH's
  default, ``structural``, picks its base parameters on the regressor of the tool0 origin,
  without the marker: position-only it keeps 25 parameters where the data determine 27 (wrist
  rotations that move an offset marker but not the tool origin, e.g. ``d_phix_wrist_3_joint``,
  stay at nominal) and leaves 0.18 mm mean (0.40 worst) model error on noise-free data; full pose it
  gives the same 30. ``ESTIMATION`` below switches it back.
* ``solve()`` runs scipy ``least_squares(method="lm")`` with finite differences, from its
  closed-form frame guess and zero kinematic errors, with its outlier exclusion (none trips
  here). Its residuals are the SE(3) log-map residuals of ``BaseCalibration``, weighted by
  ``1/sigma`` through ``calib_config["measurement_std"]`` with the benchmark's noise (0.05 mm,
  0.01 deg), as pincal's are.

Only ``solve()`` is timed (``time.perf_counter``); most of it (70-90 % in our runs) is the
``least_squares`` call, the rest FIGAROH's post-fit evaluation and quality report (printed into
a buffer). ``initialize()`` (data loading, parameter selection, which for ``excitation``
includes a preliminary fit) is not timed. The model error is the benchmark's: the marker
predicted by FIGAROH's calibrated model (``calc_updated_fkm`` with the identified joint
placements, base frame and marker) in the tracker frame, against the true one, mean over
``nominal.random_configurations(1000, 12345)``.
"""

from __future__ import annotations

import contextlib
import io
import logging
import tempfile
import time
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pinocchio as pin
import yaml
from figaroh.calibration.base_calibration import BaseCalibration
from figaroh.calibration.calibration_tools import calc_updated_fkm
from figaroh.tools.load_robot import load_robot as figaroh_load_robot

import pincal
from pincal import lie

# The benchmark's measurement noise, used as FIGAROH's measurement_std (benchmark_peer.py sets them).
SIGMA_POSITION_M = 5e-5
SIGMA_ORIENTATION_RAD = float(np.radians(0.01))
N_ERROR_CONFIGURATIONS = 1000
ERROR_SEED = 12345

# FIGAROH parameter selection (calib_config["estimation"]); {"method": "structural"} is its default.
ESTIMATION = {"method": "excitation", "excitation_k": float("inf")}
_ROBOT = None


def _robot():
    """FIGAROH's Robot for the UR10 URDF (loaded once; its meshes come from example-robot-data)."""
    global _ROBOT
    if _ROBOT is None:
        urdf = Path(pincal.robot_urdf_path("ur10"))
        # .../share/example-robot-data/robots/ur_description/urdf/ur10_robot.urdf: the package
        # directory of its "package://example-robot-data/..." meshes is .../share
        _ROBOT = figaroh_load_robot(str(urdf), package_dirs=str(urdf.parents[4]), load_by_urdf=True)
    return _ROBOT


class _UR10Calibration(BaseCalibration):
    """BaseCalibration with the cost of its examples: SE(3) log-map residuals, weighted per unit."""

    def cost_function(self, var: np.ndarray) -> np.ndarray:
        estimated = calc_updated_fkm(self.model, self.data, var, self.q_measured, self.calib_config)
        residuals = self._compute_logmap_residuals(self.PEE_measured, estimated)
        return self.apply_measurement_weighting(residuals)  # 1/measurement_std


def _config(joint_names, measurable, data_file, n_samples, estimation) -> dict:
    return {
        "robot": {"name": "ur10", "properties": {"joints": {"active_joints": list(joint_names)}}},
        "tasks": {
            "calibration": {
                "enabled": True,
                "type": "kinematic_calibration",
                "parameters": {
                    "calibration_level": "full_params",
                    "include_non_geometric": False,
                    "estimation": estimation,
                },
                "kinematics": {"base_frame": "universe", "tool_frame": "tool0"},
                "measurements": {
                    "markers": [{"name": "marker", "reference_joint": joint_names[-1], "measurable_dof": measurable}],
                    "poses": {"base_pose": [0.0] * 6, "tool_pose": [0.0] * 6},
                },
                "data": {"source_file": str(data_file), "number_of_samples": int(n_samples)},
            }
        },
    }


def _write_csv(path, joint_names, mset, full_pose) -> None:
    columns = {"x1": mset.positions[:, 0], "y1": mset.positions[:, 1], "z1": mset.positions[:, 2]}
    if full_pose:
        rpy = np.array([pin.rpy.matrixToRpy(R) for R in mset.rotations])
        columns.update({"phix1": rpy[:, 0], "phiy1": rpy[:, 1], "phiz1": rpy[:, 2]})
    for k, name in enumerate(joint_names):
        columns[name] = mset.joints[:, k]
    pd.DataFrame(columns).to_csv(path, index=False, float_format="%.17g")


def calibrate(mset, full_pose: bool, estimation=None, verbose: bool = False):
    """FIGAROH calibrator after ``solve()``, and the wall time of ``solve()`` [s]."""
    robot = _robot()
    model = robot.model
    joint_names = [model.names[j] for j in range(1, model.njoints)]
    if mset.joints.shape[1] != len(joint_names):
        raise ValueError(f"{mset.joints.shape[1]} joint values per pose for a {len(joint_names)}-joint model")
    if full_pose and mset.rotations is None:
        raise ValueError("full pose requested but the measurements have no rotations")
    measurable = [True, True, True] + [bool(full_pose)] * 3
    with tempfile.TemporaryDirectory(prefix="figaroh_runner_") as tmp:
        data_file = Path(tmp) / "calibration.csv"
        config_file = Path(tmp) / "config.yaml"
        _write_csv(data_file, joint_names, mset, full_pose)
        config = _config(joint_names, measurable, data_file, len(mset.joints), estimation or ESTIMATION)
        config_file.write_text(yaml.safe_dump(config))
        quiet = io.StringIO()
        with contextlib.redirect_stdout(quiet), warnings.catch_warnings():
            warnings.simplefilter("ignore")
            calib = _UR10Calibration(robot, str(config_file))
            calib.calib_config["known_baseframe"] = False
            calib.calib_config["known_tipframe"] = False
            calib.calib_config["measurement_std"] = {
                "position": SIGMA_POSITION_M,
                "orientation": SIGMA_ORIENTATION_RAD,
            }
            calib.initialize()
            t = time.perf_counter()
            calib.solve(enable_logging=False)
            elapsed = time.perf_counter() - t
    if verbose:
        print(quiet.getvalue())
    return calib, elapsed


def predict_marker(calib, Q) -> np.ndarray:
    """``(N, 3)`` marker positions in the measurement (tracker) frame predicted by FIGAROH's model."""
    position = [True, True, True, False, False, False]
    cfg = dict(calib.calib_config, NbSample=len(Q), measurability=position, calibration_index=3)
    flat = calc_updated_fkm(calib.model, calib.data, np.asarray(calib.var_), np.asarray(Q, float), cfg)
    return flat.reshape(3, len(Q)).T


def run(nominal, truth, marker, X, mset, full_pose):
    """``(model_error_mm, time_s)`` of FIGAROH on one benchmark case (see the module docstring)."""
    logging.getLogger("calibration").setLevel(logging.WARNING)
    calib, elapsed = calibrate(mset, full_pose)
    if calib.STATUS != "CALIBRATED":
        warnings.warn(f"FIGAROH did not converge: {calib.LM_result.message}", stacklevel=2)
    Q = nominal.random_configurations(N_ERROR_CONFIGURATIONS, ERROR_SEED)
    est = predict_marker(calib, nominal.to_q(Q))
    true = lie.act(X, lie.act(truth.forward(Q), marker))
    return float(np.linalg.norm(est - true, axis=1).mean() * 1e3), float(elapsed)
