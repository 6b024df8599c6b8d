"""`takigi plot scene BUNDLE`: a quick preview render of a bundle's glTF files.

Not the viewer (that is viewer/, three.js with the BTF shader): a small CPU z-buffer
rasteriser (numba) that reads the bundle's .glb files with an independent reader
(trimesh), samples each material's base-colour texture per pixel (perspective-correct
UVs, nearest texel), and shades with one directional light plus ambient (Lambert;
approximation: no shadows, no BTF, no tone mapping beyond sRGB encoding). It exists to
put renders of the generated stage and figure in docs/ and to eyeball user content.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from numba import njit

TEX = 256


def _load_scene(paths):
    """Triangles of every glb: (positions (T,3,3), normals (T,3,3), uv (T,3,2), tex id (T,), colour (T,3), textures)."""
    import trimesh

    tris, nrms, uvs, tid, cols, texs = [], [], [], [], [], []
    for path in paths:
        scene = trimesh.load(str(path), force="scene")
        for node in scene.graph.nodes_geometry:
            xf, gname = scene.graph[node]
            geom = scene.geometry[gname]
            if not isinstance(geom, trimesh.Trimesh) or len(geom.faces) == 0:
                continue
            v = trimesh.transform_points(geom.vertices, xf)
            f = geom.faces
            vn = geom.vertex_normals @ xf[:3, :3].T
            vn /= np.maximum(np.linalg.norm(vn, axis=1, keepdims=True), 1e-12)
            colour = np.array([0.7, 0.7, 0.7])
            t_index = -1
            uv = np.zeros((len(v), 2))
            vis = geom.visual
            mat = getattr(vis, "material", None)
            if mat is not None:
                bcf = getattr(mat, "baseColorFactor", None)
                if bcf is not None:
                    colour = np.asarray(bcf[:3], dtype=np.float64) / (255.0 if np.max(bcf) > 1.0 else 1.0)
                img = getattr(mat, "baseColorTexture", None)
                if img is not None and getattr(vis, "uv", None) is not None:
                    arr = np.asarray(img.convert("RGB").resize((TEX, TEX)), dtype=np.float64) / 255.0
                    texs.append(arr ** 2.2)       # sRGB -> ~linear (approximation)
                    t_index = len(texs) - 1
                    uv = np.asarray(vis.uv, dtype=np.float64)
                    # trimesh flips v on load (OpenGL convention); flip back to image rows
                    uv = np.stack([uv[:, 0], 1.0 - uv[:, 1]], 1)
            tris.append(v[f])
            nrms.append(vn[f])
            uvs.append(uv[f])
            tid.append(np.full(len(f), t_index, dtype=np.int64))
            cols.append(np.broadcast_to(colour ** 1.0, (len(f), 3)))
    textures = np.stack(texs) if texs else np.zeros((1, TEX, TEX, 3))
    return (np.concatenate(tris), np.concatenate(nrms), np.concatenate(uvs), np.concatenate(tid),
            np.concatenate(cols), textures)


def look_at(eye, target, up=(0.0, 1.0, 0.0)) -> np.ndarray:
    eye, target, up = (np.asarray(a, dtype=np.float64) for a in (eye, target, up))
    f = target - eye
    f /= np.linalg.norm(f)
    r = np.cross(f, up)
    r /= np.linalg.norm(r)
    u = np.cross(r, f)
    m = np.eye(4)
    m[0, :3], m[1, :3], m[2, :3] = r, u, -f
    m[:3, 3] = -m[:3, :3] @ eye
    return m


@njit(cache=True)
def _raster(clip, nrm, uvw, tid, col, tex, light, width, height, img, depth):
    n = clip.shape[0]
    for t in range(n):
        w0, w1, w2 = clip[t, 0, 3], clip[t, 1, 3], clip[t, 2, 3]
        if w0 <= 0.05 or w1 <= 0.05 or w2 <= 0.05:
            continue   # approximation: triangles crossing the near plane are dropped
        xs = np.empty(3)
        ys = np.empty(3)
        zs = np.empty(3)
        for k in range(3):
            w = clip[t, k, 3]
            xs[k] = (clip[t, k, 0] / w * 0.5 + 0.5) * width
            ys[k] = (0.5 - clip[t, k, 1] / w * 0.5) * height
            zs[k] = clip[t, k, 2] / w
        area = (xs[1] - xs[0]) * (ys[2] - ys[0]) - (xs[2] - xs[0]) * (ys[1] - ys[0])
        if abs(area) < 1e-12:
            continue
        x0 = max(int(np.floor(min(xs[0], min(xs[1], xs[2])))), 0)
        x1 = min(int(np.ceil(max(xs[0], max(xs[1], xs[2])))), width - 1)
        y0 = max(int(np.floor(min(ys[0], min(ys[1], ys[2])))), 0)
        y1 = min(int(np.ceil(max(ys[0], max(ys[1], ys[2])))), height - 1)
        for py in range(y0, y1 + 1):
            for px in range(x0, x1 + 1):
                cx, cy = px + 0.5, py + 0.5
                b0 = ((xs[1] - cx) * (ys[2] - cy) - (xs[2] - cx) * (ys[1] - cy)) / area
                b1 = ((xs[2] - cx) * (ys[0] - cy) - (xs[0] - cx) * (ys[2] - cy)) / area
                b2 = 1.0 - b0 - b1
                if b0 < 0 or b1 < 0 or b2 < 0:
                    continue
                z = b0 * zs[0] + b1 * zs[1] + b2 * zs[2]
                if z < -1.0 or z > 1.0 or z >= depth[py, px]:
                    continue
                depth[py, px] = z
                # perspective-correct attributes
                q0, q1, q2 = b0 / w0, b1 / w1, b2 / w2
                qs = q0 + q1 + q2
                nx = (q0 * nrm[t, 0, 0] + q1 * nrm[t, 1, 0] + q2 * nrm[t, 2, 0]) / qs
                ny = (q0 * nrm[t, 0, 1] + q1 * nrm[t, 1, 1] + q2 * nrm[t, 2, 1]) / qs
                nz = (q0 * nrm[t, 0, 2] + q1 * nrm[t, 1, 2] + q2 * nrm[t, 2, 2]) / qs
                nl = np.sqrt(nx * nx + ny * ny + nz * nz) + 1e-12
                ndl = abs(nx * light[0] + ny * light[1] + nz * light[2]) / nl   # two-sided
                shade = 0.35 + 0.65 * ndl
                if tid[t] >= 0:
                    u = (q0 * uvw[t, 0, 0] + q1 * uvw[t, 1, 0] + q2 * uvw[t, 2, 0]) / qs
                    v = (q0 * uvw[t, 0, 1] + q1 * uvw[t, 1, 1] + q2 * uvw[t, 2, 1]) / qs
                    tu = int(np.floor((u - np.floor(u)) * tex.shape[2])) % tex.shape[2]
                    tv = int(np.floor((v - np.floor(v)) * tex.shape[1])) % tex.shape[1]
                    for c in range(3):
                        img[py, px, c] = tex[tid[t], tv, tu, c] * col[t, c] * shade
                else:
                    for c in range(3):
                        img[py, px, c] = col[t, c] * shade


def render(paths, eye, target, width: int = 960, height: int = 540, fov_deg: float = 40.0,
           light=(0.4, 0.8, 0.45), background=(0.55, 0.62, 0.72)) -> np.ndarray:
    """Render glb files from `eye` towards `target`; returns uint8 sRGB (H, W, 3)."""
    tris, nrms, uvs, tid, cols, tex = _load_scene(paths)
    view = look_at(eye, target)
    f = 1.0 / np.tan(np.radians(fov_deg) / 2)
    near, far = 0.05, 300.0
    proj = np.array([[f * height / width, 0, 0, 0], [0, f, 0, 0],
                     [0, 0, (far + near) / (near - far), 2 * far * near / (near - far)], [0, 0, -1, 0]])
    hom = np.concatenate([tris, np.ones(tris.shape[:2] + (1,))], axis=2)
    clip = hom @ (proj @ view).T
    light = np.asarray(light, dtype=np.float64)
    light /= np.linalg.norm(light)
    img = np.empty((height, width, 3))
    img[:] = np.asarray(background) ** 2.2
    depth = np.full((height, width), np.inf)
    _raster(np.ascontiguousarray(clip), np.ascontiguousarray(nrms), np.ascontiguousarray(uvs), tid,
            np.ascontiguousarray(cols), np.ascontiguousarray(tex), light, width, height, img, depth)
    return (np.clip(img, 0, 1) ** (1 / 2.2) * 255 + 0.5).astype(np.uint8)


def render_bundle_views(bundle: str | os.PathLike, out_dir: str | os.PathLike, width: int = 960,
                        height: int = 540) -> list[Path]:
    """The docs' preview renders of a bundle: stage from the audience seat, a three-quarter
    overview, and the performer close up. Returns the PNG paths."""
    from PIL import Image

    from takigi.atomic import atomic_file
    from takigi.scene.bundle import read_bundle

    b = read_bundle(bundle)
    root = Path(bundle)
    parts = [root / b["stage"]["gltf"], root / b["performer"]["gltf"], root / b["bonfires"]["gltf"]]
    perf = np.asarray(b["performer"]["position_m"], dtype=np.float64)
    cams = {c["name"]: c for c in b["cameras"]}
    seat = cams.get("shiro_shoin")
    views = {
        "scene_shiro_shoin.png": (seat["position_m"], seat["target_m"], seat["fov_deg"]) if seat else
        ((0, 1.75, 15), (0, 1.9, 0), 40),
        "scene_overview.png": ((-12.0, 7.5, 14.0), (-2.0, 1.8, -1.0), 45),
        "scene_performer.png": (perf + [0.9, 1.2, 2.6], perf + [0, 1.0, 0], 40),
    }
    out_dir = Path(out_dir)
    written = []
    for name, (eye, target, fov) in views.items():
        img = render(parts, eye, target, width, height, fov)
        with atomic_file(out_dir / name) as tmp:
            Image.fromarray(img).save(tmp, format="PNG")
        written.append(out_dir / name)
    return written


def register(kinds) -> None:
    p = kinds.add_parser("scene", help="preview renders of a scene bundle's stage, performer and bonfires (CPU)")
    p.add_argument("bundle", help="scene bundle directory (takigi scene build)")
    p.add_argument("-o", "--out", default="docs/img", help="output folder for the PNGs (default docs/img)")
    p.add_argument("--width", type=int, default=960)
    p.add_argument("--height", type=int, default=540)
    p.set_defaults(func=_cmd)


def _cmd(args) -> int:
    for path in render_bundle_views(args.bundle, args.out, args.width, args.height):
        print(path)
    return 0
