survey:
  gsd_min_mm: -1
