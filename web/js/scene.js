// The 3D view: ground grid, shadows, an orbit camera that follows the character, and figures
// drawn as capsules (one per bone) posed by forward kinematics from recoil.v1 poses.

import * as THREE from 'three';
import { OrbitControls } from 'three/addons/controls/OrbitControls.js';

/** Global joint positions and orientations of a pose (root + local rotations). */
export function forwardKinematics(skeleton, pose) {
  const n = skeleton.joints.length;
  const pos = new Array(n), rot = new Array(n);
  const q = new THREE.Quaternion(), v = new THREE.Vector3();
  for (let j = 0; j < n; j++) {
    const r = pose.rotations[j] ?? { x: 0, y: 0, z: 0, w: 1 };
    q.set(r.x, r.y, r.z, r.w);
    const p = skeleton.joints[j].parent;
    if (p < 0) {
      const root = pose.root ?? { x: 0, y: 0, z: 0 };
      pos[j] = new THREE.Vector3(root.x, root.y, root.z);
      rot[j] = q.clone();
    } else {
      const o = skeleton.joints[j].offset;
      v.set(o[0], o[1], o[2]).applyQuaternion(rot[p]);
      pos[j] = pos[p].clone().add(v);
      rot[j] = rot[p].clone().multiply(q);
    }
  }
  return { pos, rot };
}

/**
 * A figure: one capsule per bone, all in one instanced mesh (one draw call, which keeps
 * software-rendered WebGL fast); `set(pose)` poses it.
 */
export class Figure {
  constructor(scene, skeleton, { color, opacity = 1, radius = 0.035 }) {
    this.skeleton = skeleton;
    this.bones = [];
    skeleton.joints.forEach((joint, j) => {
      const len = Math.hypot(...joint.offset);
      // Zero-length helper joints and finger bones (under 4 cm) draw nothing.
      if (joint.parent >= 0 && len >= 0.04) this.bones.push({ joint: j, parent: joint.parent });
    });
    // Lambert shading: far cheaper per pixel than PBR under software WebGL.
    const material = new THREE.MeshLambertMaterial({
      color, transparent: opacity < 1, opacity, depthWrite: opacity >= 1,
    });
    this.mesh = new THREE.InstancedMesh(new THREE.CapsuleGeometry(radius, 1, 3, 8), material, this.bones.length);
    this.mesh.castShadow = opacity >= 1;
    this.mesh.frustumCulled = false;
    this.group = new THREE.Group();
    this.group.add(this.mesh);
    scene.add(this.group);
    this.up = new THREE.Vector3(0, 1, 0);
    this.m = new THREE.Matrix4();
    this.q = new THREE.Quaternion();
    this.mid = new THREE.Vector3();
    this.scale = new THREE.Vector3();
  }

  set visible(v) { this.group.visible = v; }

  /** The joint drawn by instance `i` (for picking). */
  jointOf(i) { return this.bones[i]?.joint; }

  /** Poses the figure; returns the global joint positions. */
  set(pose, shift = null) {
    const { pos } = forwardKinematics(this.skeleton, pose);
    if (shift) pos.forEach((p) => p.add(shift));
    const dir = new THREE.Vector3();
    this.bones.forEach((b, i) => {
      const a = pos[b.parent], c = pos[b.joint];
      dir.subVectors(c, a);
      const len = dir.length();
      this.mid.addVectors(a, c).multiplyScalar(0.5);
      this.q.setFromUnitVectors(this.up, dir.normalize());
      this.scale.set(1, Math.max(len, 1e-3), 1);
      this.m.compose(this.mid, this.q, this.scale);
      this.mesh.setMatrixAt(i, this.m);
    });
    this.mesh.instanceMatrix.needsUpdate = true;
    this.positions = pos;
    return pos;
  }
}

/** The scene, camera, lights and renderer on `canvas`. */
export class View {
  constructor(canvas) {
    this.renderer = new THREE.WebGLRenderer({ canvas, antialias: false });
    this.renderer.shadowMap.enabled = true;
    this.renderer.shadowMap.type = THREE.BasicShadowMap; // one shadow sample per pixel
    this.renderer.setPixelRatio(1);
    this.scene = new THREE.Scene();
    this.scene.background = new THREE.Color(0xeef1f4);
    this.camera = new THREE.PerspectiveCamera(45, 1, 0.05, 200);
    this.camera.position.set(3.5, 2.2, 4.5);
    this.controls = new OrbitControls(this.camera, canvas);
    this.controls.target.set(0, 0.9, 0);
    this.controls.enableDamping = true;
    this.scene.add(new THREE.HemisphereLight(0xffffff, 0x8899aa, 1.2));
    const sun = new THREE.DirectionalLight(0xffffff, 2.2);
    sun.position.set(4, 8, 3);
    sun.castShadow = true;
    sun.shadow.mapSize.set(512, 512);
    Object.assign(sun.shadow.camera, { left: -6, right: 6, top: 6, bottom: -6, near: 0.5, far: 30 });
    this.sun = sun;
    this.scene.add(sun, sun.target);
    const ground = new THREE.Mesh(
      new THREE.PlaneGeometry(200, 200),
      new THREE.MeshLambertMaterial({ color: 0xd9dee3 }),
    );
    ground.rotation.x = -Math.PI / 2;
    ground.receiveShadow = true;
    this.scene.add(ground);
    const grid = new THREE.GridHelper(200, 200, 0x8a96a3, 0xb8c1ca);
    grid.position.y = 0.001;
    this.scene.add(grid);
    this.arrow = new THREE.ArrowHelper(new THREE.Vector3(1, 0, 0), new THREE.Vector3(), 0.6, 0xd23c3c, 0.15, 0.08);
    this.arrow.visible = false;
    this.scene.add(this.arrow);
    this.raycaster = new THREE.Raycaster();
  }

  /** Compiles the shaders of everything in the scene, hidden or not. */
  compile() {
    this.renderer.compile(this.scene, this.camera);
  }

  /** Draws at `scale` of the canvas's CSS pixels (dynamic resolution; the page scales it up). */
  setScale(scale) {
    this.renderer.setPixelRatio(scale);
  }

  resize() {
    const c = this.renderer.domElement;
    const w = c.clientWidth, h = c.clientHeight;
    if (c.width !== Math.floor(w * this.renderer.getPixelRatio()) || c.height !== Math.floor(h * this.renderer.getPixelRatio())) {
      this.renderer.setSize(w, h, false);
      this.camera.aspect = w / Math.max(h, 1);
      this.camera.updateProjectionMatrix();
    }
  }

  /** Keeps the camera target (and the shadow) on the character's root, moving the camera along. */
  follow(p) {
    const t = this.controls.target;
    const d = new THREE.Vector3(p.x - t.x, 0, p.z - t.z).multiplyScalar(0.1);
    t.add(d);
    this.camera.position.add(d);
    this.sun.position.set(t.x + 4, 8, t.z + 3);
    this.sun.target.position.set(t.x, 0, t.z);
  }

  /** The force arrow at `at` (Vector3) pointing along `dir` (world), length by strength. */
  showArrow(at, dir, length) {
    const d = dir.clone().normalize();
    this.arrow.position.copy(at.clone().sub(d.clone().multiplyScalar(length)));
    this.arrow.setDirection(d);
    this.arrow.setLength(length, 0.15, 0.08);
    this.arrow.visible = true;
  }

  /** The joint of `figure` under the pointer (normalized device coordinates), or null. */
  pick(figure, ndc) {
    this.raycaster.setFromCamera(ndc, this.camera);
    // The instances move every frame: a bounding sphere cached from an earlier pose would
    // make the ray miss a character that walked out of it.
    figure.mesh.computeBoundingSphere();
    const hit = this.raycaster.intersectObject(figure.mesh, false)[0];
    return hit ? { joint: figure.jointOf(hit.instanceId), point: hit.point } : null;
  }

  /** Where the pointer (normalized device coordinates) meets the level plane at height `y`. */
  groundPoint(ndc, y) {
    this.raycaster.setFromCamera(ndc, this.camera);
    const plane = new THREE.Plane(new THREE.Vector3(0, 1, 0), -y);
    return this.raycaster.ray.intersectPlane(plane, new THREE.Vector3());
  }

  /** A world point in client pixels of the canvas's page (for scripted pointer input). */
  toClient(p) {
    const v = p.clone().project(this.camera);
    const r = this.renderer.domElement.getBoundingClientRect();
    return { x: r.left + (v.x + 1) / 2 * r.width, y: r.top + (1 - v.y) / 2 * r.height };
  }

  render() {
    this.controls.update();
    this.renderer.render(this.scene, this.camera);
  }

  /** Renders now and reads the view back as RGBA at `w`×`h` (for tests; same task as the draw). */
  snapshot(w = 160, h = 90) {
    this.render();
    const c = document.createElement('canvas');
    c.width = w; c.height = h;
    const ctx = c.getContext('2d');
    ctx.drawImage(this.renderer.domElement, 0, 0, w, h);
    return Array.from(ctx.getImageData(0, 0, w, h).data);
  }
}

/** A heading-frame vector {x, y, z} in the world, for a heading of `yaw` radians about +Y. */
export function headingToWorld(v, yaw) {
  const c = Math.cos(yaw), s = Math.sin(yaw);
  return new THREE.Vector3(c * v.x + s * v.z, v.y, -s * v.x + c * v.z);
}
