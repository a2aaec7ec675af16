# Quick evaluation plan (CI, part of the test suite): one object, one seed, tiny renders, every experiment.
# Its numbers only show that every stage runs and reports sane values; the default plan is the evaluation.
name: quick
description: "mug, seed 0, 160x120 renders at 10 FPS: every experiment once, small"
objects: [mug]
seeds: [0]
workers: 1
config:                         # as --set key=value, for the scans, their replays, grasping and the trials
  sim.render_scale: 0.25        # 160x120
  sim.shadows: false
  scan.fps: 10.0
  mapper.keyframes.interval_frames: 3     # ~3.3 keyframes per second, as the default 10 frames at 30 FPS
  mapper.odometry.scale: 1.0              # odometry on the full 160x120 image
  mapper.voting.min_mask_pixels: 8        # 30 px at 640x480 is ~2 px at 160x120; keep small parts votable
conditions:
  - {object: mug, task: lift the mug by its handle, target: mug handle}
segmentation:
  top_k: [1, 3]
  noise_levels: [0.0, 1.0, 3.0]
geometry:
  pose_sources: [kinematic, odometry, fused]
  extra_hand_eye_errors: [[5.0, 1.0]]
trials:
  enabled: true
  plan:
    seed: 0
    conditions:
      - {object: mug, task: lift the mug by its handle, target: mug handle, repeats: 1}
profile:
  enabled: true
  object: mug
  seed: 0
  config: {sim.render_scale: 0.5, sim.shadows: false, scan.fps: 10.0}
  frames: 30
  realtime_fps: 30.0
  realtime_pose_sources: [kinematic, fused]
  task: lift the mug by its handle
  growth_frames: 10
  voxel_sizes_m: [0.003, 0.006]
  resolution_scales: [0.5, 1.0]
  render_frames: 2
