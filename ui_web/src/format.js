// How the HUD writes numbers: one place, so the page and the browser tests agree.
export const fmt = {
  // One decimal, without a trailing .0 (5, 2.5).
  number: (x) => String(+x.toFixed(1)),
  gsd: (mm) => (mm > 0 ? `${mm.toFixed(1)} mm` : '–'),
  distance: (m) => (m > 0 ? `${m.toFixed(2)} m` : '–'),
  speed: (v, vmax) => `${v.toFixed(2)} / ${vmax > 0 ? vmax.toFixed(2) : '–'} m/s`,
  exposure: (us, db) => `${us >= 1000 ? (us / 1000).toFixed(1) + ' ms' : Math.round(us) + ' µs'} · ${db.toFixed(1)} dB`,
  confidence: (c) => `${Math.round(100 * c)} %`,
  // Pairs on the card (durable); those kept but still with the writer are shown apart, as
  // "writing" (a power cut may lose them). Once saving stopped, nothing more is being written.
  pairs: (kept, left, durable = kept, stopped = false) => {
    const writing = stopped ? 0 : kept - durable;
    return `${durable} saved${writing > 0 ? ` +${writing} writing` : ''} · ${left} left`;
  },
  // Free space, and the time it lasts at the current saving rate when the device knows it.
  storage: (bytes, seconds) => {
    const gb = bytes / 1e9;
    const space = `${gb >= 10 ? gb.toFixed(0) : gb.toFixed(1)} GB`;
    if (!(seconds > 0)) return space;
    const h = seconds / 3600;
    return `${space} · ${h >= 1 ? h.toFixed(1) + ' h' : Math.round(seconds / 60) + ' min'}`;
  },
  // 0 = no sensor (a running CPU is never at 0 °C).
  temperature: (c, throttled) => `${c > 0 ? c.toFixed(0) : '–'} °C${throttled ? ' THROTTLED' : ''}`,
  fps: (f) => `${f.toFixed(0)} fps`,
  state: (s) => s.replace(/_/g, ' ').toUpperCase(),
};
