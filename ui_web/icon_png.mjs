// Draws the viewer's icon (the same two lenses as src/icon.svg) as PNG at build time, for
// browsers whose "add to home screen" wants raster icons (Chrome asks for 192 and 512 px).
// No image library: RGBA pixels, zlib from node, and the PNG chunks written by hand.
import { deflateSync } from 'node:zlib';

const crcTable = new Uint32Array(256).map((_, n) => {
  let c = n;
  for (let k = 0; k < 8; k++) c = c & 1 ? 0xedb88320 ^ (c >>> 1) : c >>> 1;
  return c >>> 0;
});
function crc32(bytes) {
  let c = 0xffffffff;
  for (const b of bytes) c = crcTable[(c ^ b) & 0xff] ^ (c >>> 8);
  return (c ^ 0xffffffff) >>> 0;
}
function chunk(type, data) {
  const out = Buffer.alloc(12 + data.length);
  out.writeUInt32BE(data.length, 0);
  out.write(type, 4, 'ascii');
  data.copy(out, 8);
  out.writeUInt32BE(crc32(out.subarray(4, 8 + data.length)), 8 + data.length);
  return out;
}

const hex = (h) => [1, 3, 5].map((i) => parseInt(h.slice(i, i + 2), 16));
// Shapes in the SVG's 512-unit space, painted in order; `inside(x, y)` in those units.
const shapes = [
  { colour: hex('#0b0f14'), inside: () => true },
  ...[[176, '#1fcf5a'], [336, '#3b82ff']].map(([cx, c]) => ({
    colour: hex(c), inside: (x, y) => Math.abs(Math.hypot(x - cx, y - 256) - 92) <= 18,
  })),
  ...[176, 336].map((cx) => ({ colour: hex('#f2f5f8'), inside: (x, y) => Math.hypot(x - cx, y - 256) <= 28 })),
];

// A size × size PNG (full-bleed square, so it also serves as a maskable icon), 4×4 supersampled.
export function iconPng(size) {
  const row = 1 + size * 4;
  const raw = Buffer.alloc(row * size);
  const s = 512 / size;
  for (let y = 0; y < size; y++) {
    raw[y * row] = 0; // filter: none
    for (let x = 0; x < size; x++) {
      const acc = [0, 0, 0];
      for (let sy = 0; sy < 4; sy++) {
        for (let sx = 0; sx < 4; sx++) {
          const u = (x + (sx + 0.5) / 4) * s, v = (y + (sy + 0.5) / 4) * s;
          let c = shapes[0].colour;
          for (const shape of shapes) if (shape.inside(u, v)) c = shape.colour;
          for (let k = 0; k < 3; k++) acc[k] += c[k];
        }
      }
      const o = y * row + 1 + x * 4;
      for (let k = 0; k < 3; k++) raw[o + k] = Math.round(acc[k] / 16);
      raw[o + 3] = 255;
    }
  }
  const ihdr = Buffer.alloc(13);
  ihdr.writeUInt32BE(size, 0);
  ihdr.writeUInt32BE(size, 4);
  ihdr[8] = 8; // bit depth
  ihdr[9] = 6; // RGBA
  return Buffer.concat([
    Buffer.from([0x89, 0x50, 0x4e, 0x47, 0x0d, 0x0a, 0x1a, 0x0a]),
    chunk('IHDR', ihdr), chunk('IDAT', deflateSync(raw)), chunk('IEND', Buffer.alloc(0)),
  ]);
}
