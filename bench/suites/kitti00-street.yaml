# KITTI odometry sequence 00 rendered: the street scene along KITTI 00's ground truth, stereo,
# KITTI's rectified camera (no distortion), 10 Hz, realism on (auto-exposure, vignetting, response, noise;
# no motion blur: each blur sample is a whole extra render).
name: kitti00-street
description: KITTI 00's trajectory rendered in the street scene (stereo, KITTI camera, realism on)
root: out/suites/kitti00-street
cameras: [left, right]
sequences:
  - name: "00"
    path: "00"
    synth:
      scene: {name: street}
      trajectory: {name: "${shared}/reference/evo/KITTI_00_gt.txt"}
      frames: 0
      stereo: {enabled: true}
      camera: {width: 1241, height: 376, fx: 718.856, fy: 718.856, cx: 607.1928, cy: 185.2157, rate_hz: 10, distortion: []}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
