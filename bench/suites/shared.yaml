# The real sequences shipped in ../shared/data (or $DSMLOOP_SHARED_DATA): quick to run, left camera.
name: shared
description: the real sequences in the shared data folder (KITTI 00 frames 0-199, a desk, a EuRoC V1_01 excerpt)
root: ${shared}
cameras: [left]
sequences:
  - {name: kitti00_0-199, path: kitti00_0-199}
  - {name: desk_checkerboard, path: desk_checkerboard}
  - {name: euroc_V1_01_micro, path: euroc_V1_01_micro}
