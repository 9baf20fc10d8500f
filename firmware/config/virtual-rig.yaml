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
  width: 640
  height: 512
  rate_hz: 10
  exposure_us: 4000
  gain_db: 0
  packet_size: 0                # negotiate (loopback)
  timeout_ms: 1000
  # written by `fathom-virtual-rig --calibration-out` when it starts (make demo does this)
  calibration: /tmp/fathom-virtual/rig.yaml
