# A textured wall seen by a 22° convergent rig (tests/slam/replay_command_test): cam0 is turned
# 11° from the rectified frame, so a trajectory in the wrong frame shows.
name: convergent-wall
textures: [skimage:brick.png, opencv:graf1.png, skimage:gravel.png]
randomize_textures: 3
rig: {width: 640, height: 480, focal_px: 500, pixel_pitch_um: 6.0, baseline_m: 0.27,
      convergence_deg: 22, distortion: [-0.05, 0.01, 0, 0, 0], exposure_us: 3000, rate_hz: 20}
pieces:
  - {type: quad, origin: [-4, 2.5, 0], u: [4, 0, 0], v: [0, 0, 3], texture: 0, texel_m: 0.002}
  - {type: quad, origin: [0, 2.5, 0], u: [4, 0, 0], v: [0, 0, 3], texture: 1, texel_m: 0.004}
  - {type: quad, origin: [4, 2.5, 0], u: [4, 0, 0], v: [0, 0, 3], texture: 0, texel_m: 0.002}
  - {type: quad, origin: [-4, -2, 0], u: [12, 0, 0], v: [0, 4.5, 0], texture: 2, texel_m: 0.003}
  - {type: box, base: [1, 1.5, 0], size: [0.6, 0.6, 1.0], yaw_deg: 30, texture: 1}
path:
  closed: false
  speed_mps: 0.3
  ramp_s: 0.5
  orientation: waypoints
  shake_translation_m: 0.002
  shake_rotation_deg: 0.2
  waypoints:
    - {position: [-1, -0.5, 1.3], yaw_pitch_roll_deg: [80, -10, 0]}
    - {position: [2, -0.5, 1.3], yaw_pitch_roll_deg: [100, -10, 0]}
