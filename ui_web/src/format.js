// How the HUD writes numbers: one place, so the page and the browser tests agree.
export const fmt = {
  gsd: (mm) => (mm > 0 ? `${mm.toFixed(1)} mm` : '–'),
  distance: (m) => (m > 0 ? `${m.toFixed(2)} m` : '–'),
  speed: (v, vmax) => `${v.toFixed(2)} / ${vmax > 0 ? vmax.toFixed(2) : '–'} m/s`,
  exposure: (us, db) => `${us >= 1000 ? (us / 1000).toFixed(1) + ' ms' : Math.round(us) + ' µs'} · ${db.toFixed(1)} dB`,
  confidence: (c) => `${Math.round(100 * c)} %`,
  pairs: (saved, left) => `${saved} saved · ${left} left`,
  storage: (bytes, seconds) => {
    const gb = bytes / 1e9;
    const h = seconds / 3600;
    return `${gb >= 10 ? gb.toFixed(0) : gb.toFixed(1)} GB · ${h >= 1 ? h.toFixed(1) + ' h' : Math.round(seconds / 60) + ' min'}`;
  },
  temperature: (c, throttled) => `${c.toFixed(0)} °C${throttled ? ' THROTTLED' : ''}`,
  fps: (f) => `${f.toFixed(0)} fps`,
  state: (s) => s.toUpperCase(),
};
