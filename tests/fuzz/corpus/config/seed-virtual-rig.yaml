# fathom.yaml for the virtual rig: `fathom-virtual-rig --scene tunnel` serves two GigE Vision
# cameras on loopback (127.0.0.1 and 127.0.0.2, serials FATHOM-VR0 / FATHOM-VR1); try it with
#   build/bin/fathom-virtual-rig --scene tunnel --time realtime --calibration-out /tmp/fathom-virtual/rig.yaml
#   build/bin/fathom capture --config firmware/config/virtual-rig.yaml --pairs 100
#   build/bin/fathomd --config firmware/config/virtual-rig.yaml
device:
  name: fathom-virtual
  data_dir: /tmp/fathom-virtual

cameras:
  backend: aravis
  left:
    id: FATHOM-VR0              # serial of the virtual left camera (at 127.0.0.1)
  right:
    id: FATHOM-VR1              # serial of the virtual right camera (at 127.0.0.2)
  pixel_format: BayerRG8
  width: 1280
  height: 1024
  rate_hz: 10
  exposure_us: 4000
  gain_db: 0
  packet_size: 8192             # loopback: jumbo packets, 6x fewer than the negotiated 1400 B
  timeout_ms: 1000
  # written by `fathom-virtual-rig --calibration-out` when it starts (make demo does this)
  calibration: /tmp/fathom-virtual/rig.yaml

tracking:
  # 1280x1024 pairs are tracked at 640x512 (saved at full size): the rendered rig and fathomd
  # share this machine's two cores (drivers/virtual/README.md, "make demo").
  width: 640

survey:
  # The scene's 4000 us, never changed: auto also runs at 10 Hz on a quiet machine, but on a
  # loaded one it stalled the rig (drivers/virtual/README.md, "make demo"); fixed degrades to
  # fewer pairs a second instead.
  exposure_mode: fixed
