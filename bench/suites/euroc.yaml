# The 11 real EuRoC MAV sequences in the ASL layout (<root>/<name>/mav0/cam0, cam1, state_groundtruth_estimate0).
# Put them under data/euroc/ (or set EUROC_ROOT, or pass --root DIR): see docs/bench.md.
name: euroc
description: the 11 EuRoC MAV sequences (real images, left and right camera), ASL layout
root: ${EUROC_ROOT:-data/euroc}
cameras: [left, right]
sequences:
  - {name: MH_01_easy, path: MH_01_easy}
  - {name: MH_02_easy, path: MH_02_easy}
  - {name: MH_03_medium, path: MH_03_medium}
  - {name: MH_04_difficult, path: MH_04_difficult}
  - {name: MH_05_difficult, path: MH_05_difficult}
  - {name: V1_01_easy, path: V1_01_easy}
  - {name: V1_02_medium, path: V1_02_medium}
  - {name: V1_03_difficult, path: V1_03_difficult}
  - {name: V2_01_easy, path: V2_01_easy}
  - {name: V2_02_medium, path: V2_02_medium}
  - {name: V2_03_difficult, path: V2_03_difficult}
