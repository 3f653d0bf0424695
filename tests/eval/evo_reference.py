#!/usr/bin/env python3
"""Computes the reference figures of tests/eval/evo_agreement_test.cpp with evo itself.

evo is not a dependency of dsmloop; this script only documents where the expected numbers in the
test come from. Run it with an environment that has evo's core modules importable
(evo.core.{trajectory,sync,metrics} need numpy and scipy only), e.g.
    PYTHONPATH=/path/to/evo python3 tests/eval/evo_reference.py ../shared/data/reference/evo
It reads the files with numpy (evo's file_interface would pull in rosbags), builds evo
trajectories exactly like evo's readers do, and runs evo_ape / evo_rpe's own functions.
"""
import sys

import numpy as np
from evo.core import metrics, sync
from evo.core.trajectory import PosePath3D, PoseTrajectory3D
from evo.main_ape import ape
from evo.main_rpe import rpe


def tum(path):
    m = np.loadtxt(path, comments="#")
    return PoseTrajectory3D(m[:, 1:4], np.roll(m[:, 4:8], 1, axis=1), m[:, 0])  # xyzw -> wxyz


def euroc(path):
    m = np.loadtxt(path, delimiter=",", comments="#")
    return PoseTrajectory3D(m[:, 1:4], m[:, 4:8], m[:, 0] / 1e9)


def kitti(path):
    m = np.loadtxt(path)
    poses = [np.vstack([r.reshape(3, 4), [0, 0, 0, 1]]) for r in m]
    return PosePath3D(poses_se3=poses)


REL = {
    "trans_part": metrics.PoseRelation.translation_part,
    "angle_deg": metrics.PoseRelation.rotation_angle_deg,
    "angle_rad": metrics.PoseRelation.rotation_angle_rad,
    "rot_part": metrics.PoseRelation.rotation_part,
    "full": metrics.PoseRelation.full_transformation,
}

CASES = [
    # name, reader, ref, est, metric, relation, align, scale, origin, n_to_align, delta, all_pairs
    ("fr1_orb_kf_sim3", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt",
     "ape", "trans_part", True, True, False, -1, 1, False),
    ("fr1_orb_kf_sim3_rpe", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-ORB_kf_mono.txt",
     "rpe", "trans_part", True, True, False, -1, 1, False),
    ("fr1_rgbdslam_se3", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "ape", "trans_part", True, False, False, -1, 1, False),
    ("fr1_rgbdslam_se3_angle", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "ape", "angle_deg", True, False, False, -1, 1, False),
    ("fr1_rgbdslam_none", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "ape", "trans_part", False, False, False, -1, 1, False),
    ("fr1_rgbdslam_origin_full", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "ape", "full", False, False, True, -1, 1, False),
    ("fr1_rgbdslam_rpe_deg_d5_all", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "rpe", "angle_deg", True, False, False, -1, 5, True),
    ("fr2_orb_scale_only", tum, "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt",
     "ape", "trans_part", False, True, False, -1, 1, False),
    ("fr2_orb_sim3_n100", tum, "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt",
     "ape", "trans_part", True, True, False, 100, 1, False),
    ("fr2_orb_kf_sim3_rotpart", tum, "fr2_desk_groundtruth.txt", "fr2_desk_ORB_kf_mono.txt",
     "ape", "rot_part", True, True, False, -1, 1, False),
    ("kitti_orb_sim3", kitti, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "ape", "trans_part", True, True, False, -1, 1, False),
    ("kitti_sptam_se3", kitti, "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt",
     "ape", "trans_part", True, False, False, -1, 1, False),
    ("kitti_sptam_rpe_d10", kitti, "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt",
     "rpe", "trans_part", True, False, False, -1, 10, False),
    ("v102_sim3", None, "V102_groundtruth.csv", "V102.txt",
     "ape", "trans_part", True, True, False, -1, 1, False),
    ("v102_sim3_rpe_rad", None, "V102_groundtruth.csv", "V102.txt",
     "rpe", "angle_rad", True, True, False, -1, 1, False),
]


def main(folder):
    for (name, reader, ref_f, est_f, metric, rel, align, scale, origin, n, delta, all_pairs) in CASES:
        if reader is None:
            ref, est = euroc(f"{folder}/{ref_f}"), tum(f"{folder}/{est_f}")
        else:
            ref, est = reader(f"{folder}/{ref_f}"), reader(f"{folder}/{est_f}")
        if isinstance(ref, PoseTrajectory3D):
            ref, est = sync.associate_trajectories(ref, est, 0.01, 0.0)
        if metric == "ape":
            res = ape(ref, est, REL[rel], align=align, correct_scale=scale, n_to_align=n,
                      align_origin=origin)
        else:
            res = rpe(ref, est, REL[rel], delta, metrics.Unit.frames, all_pairs=all_pairs, align=align,
                      correct_scale=scale, n_to_align=n, align_origin=origin)
        s = res.stats
        print(f'{{"{name}", {len(res.np_arrays["error_array"])}, {s["rmse"]!r}, {s["mean"]!r}, '
              f'{s["median"]!r}, {s["std"]!r}, {s["min"]!r}, {s["max"]!r}}},')


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/reference/evo")
