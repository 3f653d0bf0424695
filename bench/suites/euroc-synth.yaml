# The 11 EuRoC sequences rendered: the hall scene flown along each sequence's ground truth, stereo,
# EuRoC's distorted cameras, realism on. `dsmloop bench render euroc-synth` renders them (resumable).
name: euroc-synth
description: the 11 EuRoC trajectories rendered in the hall scene (stereo, realism on)
root: out/suites/euroc-synth
cameras: [left, right]
sequences:
  - name: MH_01_easy
    path: MH_01_easy
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/MH_01_easy.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: MH_02_easy
    path: MH_02_easy
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/MH_02_easy.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: MH_03_medium
    path: MH_03_medium
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/MH_03_medium.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: MH_04_difficult
    path: MH_04_difficult
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/MH_04_difficult.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: MH_05_difficult
    path: MH_05_difficult
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/MH_05_difficult.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: V1_01_easy
    path: V1_01_easy
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/V1_01_easy.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: V1_02_medium
    path: V1_02_medium
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/V1_02_medium.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: V1_03_difficult
    path: V1_03_difficult
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/V1_03_difficult.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: V2_01_easy
    path: V2_01_easy
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/V2_01_easy.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: V2_02_medium
    path: V2_02_medium
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/V2_02_medium.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
  - name: V2_03_difficult
    path: V2_03_difficult
    synth:
      scene: {name: hall}
      trajectory: {name: "${shared}/reference/euroc_groundtruth_tum/V2_03_difficult.txt"}
      frames: 0
      stereo: {enabled: true}
      realism: {auto_exposure: true, vignetting: 0.35, gamma: 1.8, noise_sigma: 1.5}
