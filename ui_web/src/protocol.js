// The viewer side of docs/protocol.md: decoding binary frames and building client messages.
export const PROTOCOL_VERSION = 1;
export const HEADER_BYTES = 16;
export const Kind = { THUMBNAIL: 1, MAP_POINTS: 2, KEYFRAMES: 3, SAVED_POSES: 4 };
export const FLAG_RESET = 1;
export const FLAG_IN_SYNC = 2;
export const REMOVED_CLASS = 0xff;
export const GSD_CLASSES = ['unknown', 'too_close', 'in_range', 'too_far'];
export const SPEED_CLASSES = ['unknown', 'ok', 'marginal', 'too_fast'];

// Returns {kind, version, flags, count, extra32, body (DataView after the header)} or throws.
export function decodeHeader(buffer) {
  if (buffer.byteLength < HEADER_BYTES) throw new Error('binary frame shorter than its header');
  const v = new DataView(buffer);
  const header = {
    kind: v.getUint8(0),
    version: v.getUint8(1),
    flags: v.getUint16(2, true),
    count: v.getUint32(4, true),
    extra32: v.getUint32(8, true),
    view: v,
  };
  if (header.version !== PROTOCOL_VERSION) {
    throw new Error(`binary frame version ${header.version}, expected ${PROTOCOL_VERSION}`);
  }
  return header;
}

// Map points: u32 id, f32 x y z, u8 class, u8 gsd (0.1 mm), u8 speed class, u8 multiplicity.
export function* mapPoints(header) {
  const v = header.view;
  for (let i = 0, o = HEADER_BYTES; i < header.count; i++, o += 20) {
    yield {
      id: v.getUint32(o, true),
      x: v.getFloat32(o + 4, true),
      y: v.getFloat32(o + 8, true),
      z: v.getFloat32(o + 12, true),
      cls: v.getUint8(o + 16),
      gsdMm: v.getUint8(o + 17) / 10,
      speed: v.getUint8(o + 18),
      multiplicity: v.getUint8(o + 19),
    };
  }
}

function pose(v, o) {
  const p = [];
  for (let k = 0; k < 7; k++) p.push(v.getFloat32(o + 4 * k, true));
  return p; // tx ty tz qx qy qz qw, world_from_cam
}

// Keyframes: u32 id, u32 flags (bit 0 removed), 7 × f32 pose.
export function* keyframes(header) {
  const v = header.view;
  for (let i = 0, o = HEADER_BYTES; i < header.count; i++, o += 36) {
    yield { id: v.getUint32(o, true), removed: (v.getUint32(o + 4, true) & 1) !== 0, pose: pose(v, o + 8) };
  }
}

// Saved poses: u32 id, u32 flags, f64 t_s, 7 × f32 pose, f32 gsd_m.
export function* savedPoses(header) {
  const v = header.view;
  for (let i = 0, o = HEADER_BYTES; i < header.count; i++, o += 48) {
    yield {
      id: v.getUint32(o, true),
      t: v.getFloat64(o + 8, true),
      pose: pose(v, o + 16),
      gsdM: v.getFloat32(o + 44, true),
    };
  }
}

export function thumbnailBlob(header) {
  const bytes = new Uint8Array(header.view.buffer, HEADER_BYTES, header.count);
  return new Blob([bytes], { type: 'image/jpeg' });
}

export function hello(token) {
  const m = { type: 'hello', v: PROTOCOL_VERSION, id: 0, client_time_ms: Date.now() };
  if (token) m.token = token;
  return JSON.stringify(m);
}

export function command(id, cmd, args) {
  const m = { type: 'cmd', id, cmd };
  if (args) m.args = args;
  return JSON.stringify(m);
}
