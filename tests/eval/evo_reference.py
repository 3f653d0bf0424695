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
from evo.core.trajectory import Plane, PosePath3D, PoseTrajectory3D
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


def kitti_ortho(path):
    """KITTI with each 3x3 block replaced by the nearest rotation (SVD), as dsmloop reads it.

    KITTI files are written with 6-9 digits, so their matrices are off orthonormal by up to ~3e-7;
    evo keeps them as they are, dsmloop cannot (it stores rotations as unit quaternions). Reading
    both the same way isolates the evaluation itself; the plain-evo figure is kept in one case.
    """
    m = np.loadtxt(path)
    poses = []
    for r in m:
        T = np.vstack([r.reshape(3, 4), [0, 0, 0, 1]])
        u, _, vt = np.linalg.svd(T[:3, :3])
        T[:3, :3] = u @ vt
        poses.append(T)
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
    # (delta: an int is frames; a string "<x>m" is metres of path, "<x>d"/"<x>r" degrees/radians,
    #  a trailing "ref" measures it on the reference)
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
    ("kitti_orb_sim3", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "ape", "trans_part", True, True, False, -1, 1, False),
    ("kitti_orb_rpe_100m_plain_evo", kitti, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "rpe", "trans_part", True, True, False, -1, "100m", False),
    ("kitti_sptam_se3", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt",
     "ape", "trans_part", True, False, False, -1, 1, False),
    ("kitti_sptam_rpe_d10", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_SPTAM.txt",
     "rpe", "trans_part", True, False, False, -1, 10, False),
    ("v102_sim3", None, "V102_groundtruth.csv", "V102.txt",
     "ape", "trans_part", True, True, False, -1, 1, False),
    ("v102_sim3_rpe_rad", None, "V102_groundtruth.csv", "V102.txt",
     "rpe", "angle_rad", True, True, False, -1, 1, False),
    ("kitti_orb_rpe_100m", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "rpe", "trans_part", True, True, False, -1, "100m", False),
    ("kitti_orb_rpe_100m_ref_deg", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "rpe", "angle_deg", True, True, False, -1, "100mref", False),
    ("fr1_rgbdslam_rpe_10cm_all", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "rpe", "trans_part", True, False, False, -1, "0.1m", True),
    ("fr1_rgbdslam_se3_xy_deg", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "ape", "angle_deg", True, False, False, -1, 1, False, "xy"),
    ("kitti_orb_sim3_xz", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "ape", "trans_part", True, True, False, -1, 1, False, "xz"),
    ("kitti_orb_sim3_xz_rpe_deg", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "rpe", "angle_deg", True, True, False, -1, 1, False, "xz"),
    ("kitti_orb_rpe_10deg", kitti_ortho, "KITTI_00_gt.txt", "KITTI_00_ORB.txt",
     "rpe", "trans_part", True, True, False, -1, "10d", False),
    ("fr1_rgbdslam_rpe_100mrad_all_ref", tum, "freiburg1_xyz-groundtruth.txt", "freiburg1_xyz-rgbdslam.txt",
     "rpe", "angle_deg", True, False, False, -1, "0.1rref", True),
    ("fr2_orb_rpe_50cm_all_ref", tum, "fr2_desk_groundtruth.txt", "fr2_desk_ORB.txt",
     "rpe", "trans_part", True, True, False, -1, "0.5mref", True),
]


def main(folder):
    for (name, reader, ref_f, est_f, metric, rel, align, scale, origin, n, delta, all_pairs, *plane) in CASES:
        plane = {"xy": Plane.XY, "xz": Plane.XZ, "yz": Plane.YZ}[plane[0]] if plane else None
        if reader is None:
            ref, est = euroc(f"{folder}/{ref_f}"), tum(f"{folder}/{est_f}")
        else:
            ref, est = reader(f"{folder}/{ref_f}"), reader(f"{folder}/{est_f}")
        if isinstance(ref, PoseTrajectory3D):
            ref, est = sync.associate_trajectories(ref, est, 0.01, 0.0)
        if metric == "ape":
            res = ape(ref, est, REL[rel], align=align, correct_scale=scale, n_to_align=n,
                      align_origin=origin, project_to_plane=plane)
        else:
            unit, from_ref = metrics.Unit.frames, False
            if isinstance(delta, str):
                from_ref = delta.endswith("ref")
                d = delta.replace("ref", "")
                unit = {"m": metrics.Unit.meters, "d": metrics.Unit.degrees, "r": metrics.Unit.radians}[d[-1]]
                delta = float(d[:-1])
            res = rpe(ref, est, REL[rel], delta, unit, all_pairs=all_pairs, pairs_from_reference=from_ref,
                      align=align, correct_scale=scale, n_to_align=n, align_origin=origin,
                      project_to_plane=plane)
        s = res.stats
        print(f'{{"{name}", {len(res.np_arrays["error_array"])}, {s["rmse"]!r}, {s["mean"]!r}, '
              f'{s["median"]!r}, {s["std"]!r}, {s["min"]!r}, {s["max"]!r}}},')


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "../shared/data/reference/evo")
