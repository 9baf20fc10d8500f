// The HUD a surveyor reads at a glance, and the large-type dive mode.
import { fmt } from './format.js';

const CLASS_TEXT = { too_close: 'TOO CLOSE', in_range: 'IN RANGE', too_far: 'TOO FAR', unknown: '' };
// States in which nothing useful is being recorded: dive mode turns red.
const BAD_STATES = new Set(['lost', 'relocalising', 'camera_disconnected', 'waiting_for_camera']);
const SPEED_TEXT = { ok: 'OK', marginal: 'SLOW DOWN', too_fast: 'TOO FAST', unknown: '' };

export class Hud {
  constructor(root) {
    this.root = root;
    this.fields = {};
    for (const el of root.querySelectorAll('[data-field]')) {
      (this.fields[el.dataset.field] ||= []).push(el);
    }
    this.thumbUrl = null;
  }

  set(name, text, cls) {
    for (const el of this.fields[name] || []) {
      if (el.textContent !== text) el.textContent = text;
      if (cls !== undefined) el.dataset.cls = cls;
    }
  }

  update(s) {
    this.root.dataset.seq = s.seq;
    this.root.dataset.state = s.state;
    this.set('gsd_mm', fmt.gsd(s.gsd_mm), s.gsd_class);
    this.set('gsd_class', CLASS_TEXT[s.gsd_class] || '', s.gsd_class);
    const [gmin, gmax] = s.target_gsd_mm || [0, 0];
    this.set('target', `target ${fmt.number(gmin)}–${fmt.number(gmax)} mm`);
    this.set('distance_m', fmt.distance(s.distance_m), s.gsd_class);
    this.set('speed', fmt.speed(s.speed_mps, s.v_max_mps), s.speed_class);
    this.set('speed_class', SPEED_TEXT[s.speed_class] || '', s.speed_class);
    const ratio = s.v_max_mps > 0 ? Math.min(1, s.speed_mps / s.v_max_mps) : 0;
    for (const bar of this.fields.speed_bar || []) {
      bar.style.width = `${Math.round(100 * ratio)}%`;
      bar.dataset.cls = s.speed_class;
    }
    this.set('exposure', fmt.exposure(s.exposure_us, s.gain_db));
    this.set('exposure_mode', s.exposure_mode);
    this.set('state', fmt.state(s.state), s.state);
    this.set('confidence', fmt.confidence(s.confidence), s.confidence < 0.4 ? 'low' : 'ok');
    const durable = s.pairs_durable ?? s.pairs_saved;
    this.set('pairs', fmt.pairs(s.pairs_saved, s.targets_left, durable, s.saving_stopped === true));
    this.set('pairs_saved', String(durable));
    this.set('storage', fmt.storage(s.storage_free_bytes, s.storage_left_s));
    this.set('temperature', fmt.temperature(s.temperature_c, s.throttled), s.throttled || s.temperature_c > 75 ? 'hot' : 'ok');
    this.set('fps', fmt.fps(s.fps));
    this.set('survey', s.survey || '');
    // Dive mode: one colour for the worst condition.
    this.set('clock', s.clock_synced === false ? 'clock from phone' : '');
    // The survey stopped saving (disk full, a write error): a red banner over everything.
    const stopped = s.saving_stopped === true;
    this.root.dataset.savingStopped = stopped ? 'yes' : 'no';
    this.set('saving_warning', stopped ? (s.saving_warning || 'the survey is no longer being saved') : '');
    const banner = this.root.querySelector('#saving-banner');
    if (banner && banner.hidden === stopped) banner.hidden = !stopped;
    const worst = stopped || BAD_STATES.has(s.state) || s.speed_class === 'too_fast' || s.gsd_class === 'too_far' || s.gsd_class === 'too_close'
      ? 'bad'
      : s.speed_class === 'marginal' ? 'warn' : 'good';
    this.root.dataset.worst = worst;
  }

  thumbnail(blob) {
    const url = URL.createObjectURL(blob);
    for (const img of this.fields.thumbnail || []) img.src = url;
    if (this.thumbUrl) URL.revokeObjectURL(this.thumbUrl);
    this.thumbUrl = url;
  }
}
