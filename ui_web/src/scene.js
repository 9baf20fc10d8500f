// The 3D view: sparse cloud coloured by GSD class / speed / multiplicity, trajectory, saved-pair
// frusta and the current camera, with follow mode and free orbit (touch and mouse).
import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';
import { REMOVED_CLASS } from './protocol.js';

const CLASS_COLOURS = {
  0: [0.6, 0.6, 0.6], // unknown
  1: [0.2, 0.5, 1.0], // too close: blue
  2: [0.1, 0.85, 0.3], // in range: green
  3: [1.0, 0.2, 0.15], // too far: red
};
const SPEED_COLOURS = { 0: [0.6, 0.6, 0.6], 1: [0.1, 0.85, 0.3], 2: [1.0, 0.75, 0.1], 3: [1.0, 0.2, 0.15] };

function multiplicityColour(m) {
  const t = Math.min(1, Math.max(0, (m - 2) / 18));
  // dark purple -> teal -> yellow (viridis-like)
  return [0.27 + 0.7 * t * t, 0.0 + 0.9 * t, 0.33 + 0.3 * Math.sin(Math.PI * t) - 0.2 * t];
}

export class MapView {
  constructor(canvas) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false, powerPreference: 'low-power' });
    this.renderer.setPixelRatio(Math.min(2, window.devicePixelRatio || 1));
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0x0b0f14);
    this.camera = new THREE.PerspectiveCamera(60, 1, 0.02, 500);
    this.camera.position.set(0, 2, -4);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.enableDamping = false;
    this.controls.addEventListener('start', () => {
      this.userOrbiting = true;
      if (this.follow) this.setFollow(false);
      this.onFollowChange?.(this.follow);
    });
    this.controls.addEventListener('change', () => (this.dirty = true));
    this.controls.addEventListener('end', () => (this.userOrbiting = false));
    // SLAM world: camera convention (x right, y down, z forward); shown with -y up.
    this.root = new THREE.Group();
    this.root.rotation.x = Math.PI;
    this.scene.add(this.root);
    this.scene.add(new THREE.AxesHelper(0.3));

    this.capacity = 0;
    this.count = 0;
    this.ids = new Map(); // point id -> index
    this.idAt = [];
    this.attrs = []; // per index: [cls, speed, multiplicity]
    this.colourMode = 'gsd';
    this.pointsGeometry = new THREE.BufferGeometry();
    this.grow(16384);
    this.points = new THREE.Points(
      this.pointsGeometry,
      new THREE.PointsMaterial({ size: 3, sizeAttenuation: false, vertexColors: true }),
    );
    this.points.frustumCulled = false;
    this.root.add(this.points);

    this.keyframes = new Map();
    this.trajectory = new THREE.Line(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0xffcc33 }));
    this.trajectory.frustumCulled = false;
    this.root.add(this.trajectory);
    this.saved = new Map();
    this.frusta = new THREE.LineSegments(new THREE.BufferGeometry(), new THREE.LineBasicMaterial({ color: 0x66ccff }));
    this.frusta.frustumCulled = false;
    this.root.add(this.frusta);
    this.current = new THREE.LineSegments(this.frustumGeometry(0.25), new THREE.LineBasicMaterial({ color: 0xffffff }));
    this.current.visible = false;
    this.root.add(this.current);

    this.follow = true;
    this.dirty = true;
    this.trajDirty = false;
    this.frustaDirty = false;
    this.lastPose = null;
    this.resize();
    window.addEventListener('resize', () => this.resize());
    const loop = () => {
      this.frame();
      requestAnimationFrame(loop);
    };
    requestAnimationFrame(loop);
  }

  grow(capacity) {
    const pos = new Float32Array(capacity * 3);
    const col = new Float32Array(capacity * 3);
    if (this.capacity > 0) {
      pos.set(this.pointsGeometry.attributes.position.array.subarray(0, this.count * 3));
      col.set(this.pointsGeometry.attributes.color.array.subarray(0, this.count * 3));
    }
    this.pointsGeometry.setAttribute('position', new THREE.BufferAttribute(pos, 3));
    this.pointsGeometry.setAttribute('color', new THREE.BufferAttribute(col, 3));
    this.capacity = capacity;
    this.pointsGeometry.setDrawRange(0, this.count);
  }

  colourOf(a) {
    if (this.colourMode === 'speed') return SPEED_COLOURS[a[1]] || SPEED_COLOURS[0];
    if (this.colourMode === 'multiplicity') return multiplicityColour(a[2]);
    return CLASS_COLOURS[a[0]] || CLASS_COLOURS[0];
  }

  setColourMode(mode) {
    this.colourMode = mode;
    const col = this.pointsGeometry.attributes.color.array;
    for (let i = 0; i < this.count; i++) col.set(this.colourOf(this.attrs[i]), i * 3);
    this.pointsGeometry.attributes.color.needsUpdate = true;
    this.dirty = true;
  }

  clearPoints() {
    this.ids.clear();
    this.idAt.length = 0;
    this.attrs.length = 0;
    this.count = 0;
    this.pointsGeometry.setDrawRange(0, 0);
    this.dirty = true;
  }

  applyPoints(records) {
    let pos = this.pointsGeometry.attributes.position.array;
    let col = this.pointsGeometry.attributes.color.array;
    for (const p of records) {
      let i = this.ids.get(p.id);
      if (p.cls === REMOVED_CLASS) {
        if (i === undefined) continue;
        const last = this.count - 1;
        if (i !== last) {
          pos.copyWithin(i * 3, last * 3, last * 3 + 3);
          col.copyWithin(i * 3, last * 3, last * 3 + 3);
          this.idAt[i] = this.idAt[last];
          this.attrs[i] = this.attrs[last];
          this.ids.set(this.idAt[i], i);
        }
        this.ids.delete(p.id);
        this.idAt.length = last;
        this.attrs.length = last;
        this.count = last;
        continue;
      }
      if (i === undefined) {
        if (this.count === this.capacity) {
          this.grow(this.capacity * 2);
          pos = this.pointsGeometry.attributes.position.array;
          col = this.pointsGeometry.attributes.color.array;
        }
        i = this.count++;
        this.ids.set(p.id, i);
        this.idAt[i] = p.id;
      }
      pos[i * 3] = p.x;
      pos[i * 3 + 1] = p.y;
      pos[i * 3 + 2] = p.z;
      this.attrs[i] = [p.cls, p.speed, p.multiplicity];
      col.set(this.colourOf(this.attrs[i]), i * 3);
    }
    this.pointsGeometry.attributes.position.needsUpdate = true;
    this.pointsGeometry.attributes.color.needsUpdate = true;
    this.pointsGeometry.setDrawRange(0, this.count);
    this.dirty = true;
  }

  clearKeyframes() {
    this.keyframes.clear();
    this.trajDirty = true;
  }
  applyKeyframes(records) {
    for (const k of records) {
      if (k.removed) this.keyframes.delete(k.id);
      else this.keyframes.set(k.id, k.pose);
    }
    this.trajDirty = true;
  }
  clearSaved() {
    this.saved.clear();
    this.frustaDirty = true;
  }
  applySaved(records) {
    for (const s of records) this.saved.set(s.id, s.pose);
    this.frustaDirty = true;
  }

  // A camera frustum (apex at the centre, looking along +z) as line segments.
  frustumGeometry(size) {
    const w = size * 0.6, h = size * 0.45, d = size;
    const c = [[-w, -h, d], [w, -h, d], [w, h, d], [-w, h, d]];
    const v = [];
    for (let k = 0; k < 4; k++) v.push(0, 0, 0, ...c[k], ...c[k], ...c[(k + 1) % 4]);
    const g = new THREE.BufferGeometry();
    g.setAttribute('position', new THREE.Float32BufferAttribute(v, 3));
    return g;
  }

  rebuildTrajectory() {
    const ids = [...this.keyframes.keys()].sort((a, b) => a - b);
    const v = new Float32Array(ids.length * 3);
    ids.forEach((id, i) => v.set(this.keyframes.get(id).slice(0, 3), i * 3));
    this.trajectory.geometry.dispose();
    this.trajectory.geometry = new THREE.BufferGeometry();
    this.trajectory.geometry.setAttribute('position', new THREE.BufferAttribute(v, 3));
  }

  rebuildFrusta() {
    const template = this.frustumGeometry(0.08).attributes.position.array;
    const v = new Float32Array(this.saved.size * template.length);
    const m = new THREE.Matrix4();
    const p = new THREE.Vector3();
    let o = 0;
    for (const pose of this.saved.values()) {
      m.compose(new THREE.Vector3(pose[0], pose[1], pose[2]), new THREE.Quaternion(pose[3], pose[4], pose[5], pose[6]), new THREE.Vector3(1, 1, 1));
      for (let k = 0; k < template.length; k += 3) {
        p.set(template[k], template[k + 1], template[k + 2]).applyMatrix4(m);
        v[o++] = p.x;
        v[o++] = p.y;
        v[o++] = p.z;
      }
    }
    this.frusta.geometry.dispose();
    this.frusta.geometry = new THREE.BufferGeometry();
    this.frusta.geometry.setAttribute('position', new THREE.BufferAttribute(v, 3));
  }

  setPose(pose) {
    if (!pose) {
      this.current.visible = false;
      this.dirty = true;
      return;
    }
    this.current.visible = true;
    this.current.position.set(pose[0], pose[1], pose[2]);
    this.current.quaternion.set(pose[3], pose[4], pose[5], pose[6]);
    this.current.updateMatrixWorld();
    if (this.follow) {
      const eye = new THREE.Vector3();
      this.current.getWorldPosition(eye);
      const target = new THREE.Vector3(0, 0, 1.5).applyMatrix4(this.current.matrixWorld);
      const back = new THREE.Vector3(0, -0.6, -1.8).applyMatrix4(this.current.matrixWorld);
      const delta = target.clone().sub(this.controls.target);
      this.controls.target.copy(target);
      if (!this.lastPose) this.camera.position.copy(back);
      else this.camera.position.add(delta);
    }
    this.lastPose = pose;
    this.dirty = true;
  }

  setFollow(on) {
    this.follow = on;
    if (on && this.lastPose) {
      this.lastPose = null;
      this.setPose(this.current.visible ? [...this.current.position.toArray(), ...this.current.quaternion.toArray()] : null);
    }
  }

  resize() {
    const canvas = this.renderer.domElement;
    const w = canvas.clientWidth || 1, h = canvas.clientHeight || 1;
    this.renderer.setSize(w, h, false);
    this.camera.aspect = w / h;
    this.camera.updateProjectionMatrix();
    this.dirty = true;
  }

  frame() {
    if (this.trajDirty) {
      this.rebuildTrajectory();
      this.trajDirty = false;
      this.dirty = true;
    }
    if (this.frustaDirty) {
      this.rebuildFrusta();
      this.frustaDirty = false;
      this.dirty = true;
    }
    const canvas = this.renderer.domElement;
    if (canvas.width !== Math.floor(canvas.clientWidth * this.renderer.getPixelRatio())) this.resize();
    if (!this.dirty) return;
    this.controls.update();
    this.renderer.render(this.scene, this.camera);
    this.dirty = false;
  }
}
