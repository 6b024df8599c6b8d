// One camera whose frustum holds both eyes' frusta, for the passes drawn once per XR frame and
// shared by the eyes (the floor's mirror image: docs/exhibit.md, "Frame budget").
//
// three.js 0.187's XR camera (WebXRManager.getCamera) carries the *left* eye's pose and
// projection, so a pass rendered from it misses the strip the right eye sees beyond the left
// eye's frustum. The union camera is the construction of three.js's former
// WebXRManager.setProjectionFromUnion (r1xx; after the Oculus "combined frustum" culling note):
// in the left eye's frame, with eye separation d along x and the frusta's tangents
// (left l, right r, bottom b, top t, read from each projection matrix), put the camera
// z = d / (r_R - l_L) behind the eyes and x = -l_L z from the left eye, so that its left plane is
// the left eye's and its right plane the right eye's; top and bottom take the larger tangents
// (the camera stands behind both eyes, so their vertical extents lie inside its own); near and
// far move back by z, keeping the eyes' near plane where it was. Exact for eyes that share an
// orientation and differ only along x (every current headset's views; iwer's emulated ones);
// a small y or z offset between the eyes is ignored (the midpoint's is used).
import * as THREE from 'three';

/** Tangents and near/far of a perspective projection matrix (three.js / OpenGL convention). */
export function frustumOf(p: THREE.Matrix4): { l: number; r: number; b: number; t: number; near: number; far: number } {
  const e = p.elements;
  return {
    l: (e[8] - 1) / e[0], r: (e[8] + 1) / e[0], b: (e[9] - 1) / e[5], t: (e[9] + 1) / e[5],
    near: e[14] / (e[10] - 1), far: e[14] / (e[10] + 1),
  };
}

const pL = new THREE.Vector3(), pR = new THREE.Vector3(), q = new THREE.Quaternion(), s = new THREE.Vector3();
const toLeft = new THREE.Matrix4(), off = new THREE.Vector3();

/** Set `out` (matrixWorld, matrixWorldInverse, projection) to the union of the eyes of `xr`
 *  (renderer.xr.getCamera() after updateCamera). One eye: that eye. Returns `out`. */
export function unionCamera(xr: THREE.ArrayCamera, out: THREE.PerspectiveCamera): THREE.PerspectiveCamera {
  const cams = xr.cameras;
  out.matrixAutoUpdate = false;
  if (cams.length < 2) {
    const c = cams[0] ?? xr;
    out.matrixWorld.copy(c.matrixWorld);
    out.projectionMatrix.copy(c.projectionMatrix);
    const f = frustumOf(c.projectionMatrix);
    out.near = f.near; out.far = f.far;
  } else {
    const L = cams[0], R = cams[cams.length - 1];
    pL.setFromMatrixPosition(L.matrixWorld);
    pR.setFromMatrixPosition(R.matrixWorld);
    toLeft.copy(L.matrixWorld).invert();
    off.copy(pR).applyMatrix4(toLeft);               // the right eye in the left eye's frame
    const d = Math.max(off.x, 0);
    const fL = frustumOf(L.projectionMatrix), fR = frustumOf(R.projectionMatrix);
    const left = Math.min(fL.l, fR.l), right = Math.max(fL.r, fR.r);
    const z = right - left > 1e-9 ? d / (right - left) : 0;
    const x = -left * z;
    L.matrixWorld.decompose(s, q, new THREE.Vector3());
    // position: the left eye moved x right, z back and the eyes' mean y and z offset, in its own frame
    const local = new THREE.Vector3(x, off.y / 2, z + off.z / 2);
    const pos = local.applyMatrix4(L.matrixWorld);
    out.matrixWorld.compose(pos, q, new THREE.Vector3(1, 1, 1));
    const near = fL.near + z, far = fL.far + z;       // the eyes' near plane stays where it was
    const top = Math.max(fL.t, fR.t), bottom = Math.min(fL.b, fR.b);
    // makePerspective takes the extents on the union's own near plane (tangent x its near)
    out.projectionMatrix.makePerspective(left * near, right * near, top * near, bottom * near, near, far);
    out.near = near; out.far = far;                   // the Reflector reads .far (three's background pass)
  }
  out.matrixWorldInverse.copy(out.matrixWorld).invert();
  out.projectionMatrixInverse.copy(out.projectionMatrix).invert();
  out.matrix.copy(out.matrixWorld);
  out.matrix.decompose(out.position, out.quaternion, out.scale);
  return out;
}
