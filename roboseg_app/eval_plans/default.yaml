# Default evaluation plan (`make eval`, `roboseg eval`): the whole object library, every experiment.
# Sized to finish well inside 30 minutes on a shared 2-core CPU machine: the library scans render at 320x240
# and 15 FPS (scanning is the expensive part on this CPU); the runtime profile uses its own 640x480 scan.
name: default
description: "9 library objects x seeds 0, 1, 320x240 at 15 FPS; noise sweep x0-x4, K=1 vs K=3; 3 pose sources at 1.5 mm/0.3 deg and 5 mm/1 deg hand-eye error; 9 grasp conditions; 9 trials; 640x480 runtime profile"
objects: all
seeds: [0, 1]
workers: 2                          # recordings evaluated in parallel processes (both cores)
config:                             # as --set key=value, for the library scans, their replays, grasping and trials
  sim.render_scale: 0.5             # 320x240 renders (the segmenter noise stays the default, in pixels)
  sim.shadows: false                # shadow passes double the colour render time and change nothing measured
  scan.fps: 15.0                    # half the frames of a 30 FPS scan along the same trajectory
  mapper.keyframes.interval_frames: 5    # keeps the default keyframe rate in time (10 frames at 30 FPS)
  mapper.odometry.scale: 1.0        # odometry on the full 320x240 image, as the default does at 640x480
conditions:                         # grasp indexing: one task per object; target = the part that counts
  - {object: mug, task: lift the mug by its handle, target: mug handle}
  - {object: big_pot, task: carry the big pot, target: big pot side handle}
  - {object: double_handle_pot, task: carry the pot, target: pot handle}
  - {object: hammer, task: hand the hammer to a person, target: hammer head}
  - {object: kitchen_knife, task: hand the knife to a person, target: knife blade}
  - {object: watering_can, task: pour water, target: watering can handle}
  - {object: screwdriver, task: tighten a screw with the screwdriver, target: screwdriver handle}
  - {object: kettle, task: pour tea from the kettle, target: kettle handle}
  - {object: bottle, task: pick up the bottle, target: bottle body}
segmentation:
  top_k: [1, 3]                     # 1 = last label wins, 3 = the default voting
  noise_levels: [0.0, 1.0, 2.0, 4.0]     # multiples of the default simulated-segmenter noise
geometry:
  pose_sources: [kinematic, odometry, fused]
  extra_hand_eye_errors: [[5.0, 1.0]]    # mm, deg: re-derived from each recording's joint readings
trials:
  enabled: true                     # null plan: the conditions above, one trial each (seeds from the trial runner)
  plan: null
profile:
  enabled: true
  object: mug
  seed: 0
  config: {sim.shadows: false, scan.fps: 15.0}   # 640x480, default mapper settings
  frames: 150                       # 5 s of camera at 30 FPS
  realtime_fps: 30.0
  realtime_pose_sources: [kinematic, fused]
  task: lift the mug by its handle
  growth_frames: 60
  voxel_sizes_m: [0.002, 0.003, 0.004, 0.006]
  resolution_scales: [0.25, 0.5, 1.0]
  render_frames: 8
