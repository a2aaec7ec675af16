# The real cell: UR5 (CB3 or e-Series) over ur-rtde, Robotiq 2F-85 over its URCap socket, wrist RealSense D435i,
# Qwen3-VL behind an OpenAI-compatible endpoint, SAM3 and AnyGrasp.
# Copy this file, fill in the values marked EDIT, and pass it with --config (it is merged over the defaults):
#   roboseg --config my_cell.yaml run --object mug --task "lift the mug by its handle" --out runs/mug1
# Units: m, rad, s, N. Frames: base = the UR controller's base frame (README "Frames and units").
profile: real

hardware:
  ur_host: 192.168.1.10            # EDIT: UR controller IP (robot in remote control, RTDE enabled)
  rtde_frequency_hz: -1            # -1 = the controller's own rate (500 Hz e-Series, 125 Hz CB3)
  servo_lookahead_s: 0.1           # servoJ lookahead [s], 0.03-0.2
  servo_gain: 300                  # servoJ proportional gain, 100-2000
  gripper_host: null               # Robotiq URCap socket host; null = ur_host
  gripper_port: 63352              # Robotiq URCap socket port
  gripper_open_position: 0         # position register fully open (calibrate with the URCap)
  gripper_closed_position: 255     # position register fully closed
  camera_serial: null              # EDIT: RealSense serial (rs-enumerate-devices); null = the first camera found
  camera_recording: null           # a .bag/.db3 to replay instead of the live camera
  joint_poll_hz: 125               # joint-state sampling that gives every frame its kinematic pose [Hz]

robot:
  tcp_offset:                      # flange -> pad centre of the 2F-85 (with its coupling) [m, rad]
    xyz: [0.0, 0.0, 0.155]
    rpy: [0.0, 0.0, 0.0]
  hand_eye:                        # EDIT: flange -> camera optical frame, from your hand-eye calibration [m, rad]
    xyz: [0.0, -0.085, 0.035]
    rpy: [-0.20943951023931956, 0.0, 0.0]
  home_q: [3.141592653589793, -1.7, 1.7, -1.57, -1.57, 0.0]   # EDIT: a pose looking down at the placement spot [rad]
  speed_scale: 0.2                 # share of the UR5 joint limits trajectories use

camera:
  fps: 30.0                        # aligned depth -> colour, 640x480 (intrinsics come from the device)

perception:
  discovery:
    backend: openai                # Qwen3-VL on vLLM / SGLang / Ollama
    attempts: 2                    # tries before falling back
    fallback_parts: []             # EDIT (optional): part list used when the VLM fails, e.g. [mug body, mug handle]
    cache_file: ~/.cache/roboseg/discovery_cache.json   # last good answer per object (second fallback)
    openai:
      base_url: http://localhost:8000/v1                # EDIT: the endpoint; requests go to {base_url}/chat/completions
      model: Qwen/Qwen3-VL-8B-Instruct                   # EDIT: the model name the server knows
      api_key_env: ROBOSEG_VLM_API_KEY                   # env var holding the key (never put the key here)
      timeout_s: 60.0
  segmenter:
    backend: sam3
    sam3:
      checkpoint: /models/sam3     # EDIT: local folder with config.json, weights and tokenizer (never downloaded)
      device: cuda
      dtype: bfloat16
  resolver:
    backend: offline               # or llm (the discovery endpoint, text only)

grasp:
  proposer: anygrasp               # falls back to the built-in antipodal proposer (run.proposer_fallback)
  anygrasp:
    sdk_dir: /opt/anygrasp_sdk/grasp_detection                  # EDIT: folder with gsnet and license/
    checkpoint_path: /opt/anygrasp_sdk/log/checkpoint_detection.tar  # EDIT

motion:
  safety:
    workspace_box_m: [0.10, 0.90, -0.55, 0.55, 0.005, 0.90]   # EDIT: TCP box in the base frame [m]
    tcp_floor_z_m: 0.005           # lowest TCP height (table top + clearance) [m]
    max_joint_velocity_rad_s: [1.0, 1.0, 1.0, 1.5, 1.5, 1.5]
    max_tcp_speed_mps: 0.25
    max_gripper_force_n: 100.0
    dry_run: false                 # true: plan and record every motion, never move the robot
  execution:
    grip_force_n: 40.0             # EDIT: conservative first-run force [N]; heavy objects held by a side handle
                                   # need more (the twin holds 1-1.5 kg pots only at 100 N = max_gripper_force_n)
    hold_s: 1.0
    place_back: true

run:
  scan_target: fixed               # the real cell does not know where the object is: scan around this point
  scan_target_m: [0.45, 0.10, 0.06]   # EDIT: the placement spot (object middle) in the base frame [m]
  object_parts_as_fallback: false  # an object name on the real cell is only a hint
  drain_timeout_s: 120.0
