# fathom.yaml: the settings of fathomd (and of `fathom capture`, `fathom replay`).
#
# Every key is shown with its default; leave a key out to keep the default. Unknown keys,
# values of the wrong type, values out of range and contradictions are errors that name the
# key, so a typo never goes unnoticed. Relative paths are taken from this file's folder.
# Reference: docs/formats.md, "fathom.yaml reference".

device:
  name: "fathom"                # shown in the phone viewer and written into every survey
  data_dir: "/var/lib/fathom"   # surveys and the map database are written here
  token_file: ""                # the control token; "" = <data_dir>/control_token

cameras:
  backend: aravis               # aravis | libcamera | v4l2 | replay
  left:
    id: ""                      # cam0. aravis: serial, user id, IP address or Aravis device id;
                                # libcamera: camera id; v4l2: /dev/videoN; unused by replay
  right:
    id: ""                      # cam1, as for left; must differ from left
  pixel_format: BayerRG8        # Mono8, BayerRG8, BayerGR8, BayerGB8, BayerBG8, RGB8 or BGR8
  width: 0                      # region of interest in pixels, [0, 16384]; 0 = full sensor
  height: 0                     # [0, 16384]; 0 = full sensor
  offset_x: 0                   # [0, 16384]; must be 0 when width is 0
  offset_y: 0                   # [0, 16384]; must be 0 when height is 0
  rate_hz: 15                   # trigger rate, [0, 200]; 0 = as fast as the cameras go
  exposure_us: 5000             # initial exposure, [1, 1e6] us, less than one frame period
  gain_db: 0                    # initial analogue gain, [0, 48] dB
  packet_size: 0                # GigE Vision packet size; 0 = negotiate, else [576, 9216]
  timeout_ms: 1000              # a buffer later than this after its trigger is lost, [10, 60000]
  calibration: ""               # rig calibration YAML (docs/formats.md); "" = none
                                # (the replay backend then uses the dataset's own calibration)
  replay:
    path: ""                    # dataset folder: EuRoC/ASL, KITTI odometry or a fathom survey;
                                # required when backend is replay
    realtime: false             # true: pace frames at the recorded rate; false: as fast as possible
    survey_only: false          # fathomd: play pairs only while a survey is open, never drop one
                                # (a survey then holds the whole dataset, as fathom replay's)

gpio:
  enabled: false                # use libgpiod buttons and the status LED
  backend: gpiod                # gpiod, or fake: lines simulated through files (tests)
  fake_dir: ""                  # the fake's folder (inputs, outputs), with backend fake
  chip: "gpiochip0"             # the GPIO chip (name or /dev/gpiochipN)
  start_stop_line: 17           # line offsets, [0, 511], all different
  pause_line: 27
  mark_line: 22
  led_line: 23
  active_low: true              # buttons (reed switches) pull the line to ground
  debounce_ms: 30               # [0, 1000]
  long_press_ms: 1000           # [100, 10000], more than debounce_ms
  storage_low_min: 10           # LED "storage low" below this many minutes left; 0 never

tracking:
  width: 0                      # image width tracking works at; 0 = full resolution,
                                # else [160, cameras.width]
  features: 1000                # ORB features per image, [100, 20000]
  pyramid_levels: 8             # [1, 16]
  scale_factor: 1.2             # between pyramid levels, [1.05, 2]
  fisheye_hfov_deg: 90          # fisheye cameras: field of view of the rectified pinhole
                                # across the width, [30, 150] degrees
  threaded_mapping: true        # local mapping on its own thread; false: on the tracking
                                # thread (slower, a replay then repeats exactly)
  loop_closing: false           # the global map (place index, loops, pose graph); off until
                                # validated (docs/slam-issue15.md)
  revisit_defer_s: 10.0         # with loop_closing: seconds a revisit is left to the loop
                                # closer before the tracker joins the earlier pass itself
  reject_moving_points: true    # erase map points that move (fish, drifting snow) or are no
                                # longer found; keep rejected features out of new points
  near_point_ratio: 0           # under water: no map points nearer than this x the far depth
                                # (marine snow); 0.7 for seabed surveys, 0 off, [0, 0.95]
  replay_mapping_lag_keyframes: 2  # fathom replay, threaded: the tracker waits while mapping
                                # holds more keyframes, BA always runs; -1: as live, [-1, 8]

survey:
  gsd_min_mm: 1.0               # wanted ground sample distance range, [0.01, 1000] mm/pixel;
  gsd_max_mm: 2.0               # gsd_min_mm < gsd_max_mm (blue: too close, red: too far)
  overlap: 0.8                  # wanted overlap between saved pairs along the motion, [0, 0.95]
  blur_tolerance_px: 1.0        # motion blur allowed, [0.1, 10] pixels; sets the speed limit
  capture_mode: overlap         # overlap | new_points | targets | timed
  timed_rate_hz: 1.0            # timed mode's save rate, [0.01, 200] Hz, at most cameras.rate_hz
  targets_file: ""              # targets to capture; required when capture_mode is targets
  exposure_mode: auto           # auto: metered on in-range features | manual: set from the
                                # viewer or buttons | fixed: cameras.exposure_us, never changed
  exposure_target: 0.45         # wanted mean brightness of metered patches, [0.05, 0.95]
  sparse:                       # sparse.ply, the tie points taken home (sparse_map.ply: the map)
    filter: true                # false: sparse.ply is the whole map
    min_pairs: 3                # saved pairs that must observe a point, [1, 1000]
    min_parallax_deg: 3.0       # largest angle between its observing rays, [0, 90] degrees
    max_error_px: 0.5           # reprojection error allowed per observation, [0.05, 100] px

web:
  port: 8080                    # HTTP and WebSocket (/ws) port, [0, 65535]; 0 = any free port
  bind: "0.0.0.0"               # IPv4 or IPv6 address to listen on
  max_clients: 8                # phones connected at once, [1, 64]
  status_rate_hz: 10            # status messages per second to each phone, [0.5, 60]
  thumbnail_rate_hz: 2          # live thumbnails per second, [0, 30]; 0 = none

realtime:
  capture_priority: 10          # capture thread's SCHED_FIFO priority, [0, 99]; 0 = normal.
                                # Clamped to LimitRTPRIO (20 in fathomd.service); stats.json's
                                # "threads" says what each thread got and why
  tracking_priority: 0          # tracking thread's SCHED_FIFO priority, [0, 99]
  capture_cpu: -1               # pin capture to this CPU, [-1, 1023]; -1 = any
  tracking_cpu: -1              # pin tracking to this CPU; -1 = any
