"""The flame close-up job shared by tests/browser/test_flames.py and bench/bench_flames.py:
one page, the camera 1.6 m in front of the fire nearest the default camera (looking at the
flame's foot + 0.6 m, level), the other fires' flames, sparks and smoke hidden, and a list of
frames rendered at chosen times with chosen parts shown."""

from __future__ import annotations

import json

from takigi.view.browser import run_job
from takigi.view.render import viewer_query
from takigi.view.server import ViewerServer

# Puts the camera in front of the fire nearest to the default camera; returns its index, the
# flame foot, the height, and s(t) of that fire on a 0.05 s grid over one flicker loop.
PLACE_JS = """(() => {
  const a = window.takigi.app, V = a.camera.position.constructor;
  const cam = a.camera.position.clone();
  let k = 0;
  a.flames.forEach((f, i) => { if (f.mesh.position.distanceTo(cam) < a.flames[k].mesh.position.distanceTo(cam)) k = i; });
  const f = a.flames[k], foot = f.mesh.position.clone();
  const dir = new V(cam.x - foot.x, 0, cam.z - foot.z).normalize();
  const tgt = foot.clone().add(new V(0, 0.55, 0));
  a.camera.fov = 45; a.camera.near = 0.05; a.camera.far = 200;
  a.camera.position.copy(tgt.clone().addScaledVector(dir, %(dist)s).add(new V(0, 0.3, 0)));
  a.controls.target.copy(tgt); a.camera.lookAt(tgt); a.camera.updateProjectionMatrix(); a.camera.updateMatrixWorld(true);
  a.follow = null;
  window.takigiFlameK = k;
  window.takigiShow = (parts, others) => {
    a.flames.forEach((x, i) => { const me = i === k;
      x.mesh.visible = parts.includes('flame') && (me || others);
      if (a.sparks) a.sparks[i].points.visible = parts.includes('sparks') && (me || others);   // absent in the old viewer
      if (a.smoke) a.smoke[i].mesh.visible = parts.includes('smoke') && (me || others); });
    for (const s of [a.bundle.stage.scene, a.bundle.performer.scene, a.bundle.bonfires.scene]) s.visible = parts.includes('scene');
  };
  const idx = f.site.fireIndex, s = [];
  for (let i = 0; i < 200; i++) s.push([i / 20, a.rig.signal(idx, i / 20)]);
  // the time whose s(t) is at quantile q of the loop's grid (the tests' low / mid / high flame)
  const sorted = s.slice().sort((x, y) => x[1] - y[1]);
  window.takigiPick = (q) => sorted[Math.min(sorted.length - 1, Math.round(q * (sorted.length - 1)))][0];
  const top = foot.clone().add(new V(0, 1.3 * f.fire.flameHeight, 0)).project(a.camera);
  const base = foot.clone().project(a.camera);
  return { k, foot: [foot.x, foot.y, foot.z], height: f.fire.flameHeight, signal: s,
           top_px: [(top.x + 1) / 2 * %(w)s, (1 - top.y) / 2 * %(h)s], base_px: [(base.x + 1) / 2 * %(w)s, (1 - base.y) / 2 * %(h)s] };
})()"""


def frame_step(t: float | str, parts=("scene", "flame", "sparks", "smoke"), ids: bool = False, black: bool = False) -> dict:
    """A step rendering the frame (or the ID pass) at t with only `parts` shown; `black`: the
    background black too (the flame's own light measured alone)."""
    show = f"window.takigiShow({json.dumps(list(parts))}, false)"
    bg = ("(() => { const a = window.takigi.app; window.takigiBg = a.scene.background; a.applySky = () => {}; "
          "a.scene.background = null; if (a.skyBackdrop) a.skyBackdrop.group.visible = false; })()") if black else "0"
    fn = "renderIdsAt" if ids else "renderAt"
    return {"expr": f"({show}, {bg}, window.takigi.{fn}({t}))"}


def flame_job(bundle_dir, steps, width: int, height: int, dist: float = 1.6, viewer_dist=None,
              timing: tuple[str, int] | None = None) -> dict:
    """Run the close-up page with `steps` (frame_step dicts) after the placement; returns
    {"placed": ..., "frames": [...], "out": the job result}."""
    place = PLACE_JS % {"dist": dist, "w": width, "h": height}
    with ViewerServer(bundle_dir, viewer_dir=viewer_dist) as srv:
        out = run_job({"url": f"{srv.url}index.html?{viewer_query(width, height)}",
                       "width": width, "height": height, "wait": "window.takigi.ready",
                       "steps": [{"expr": place}, *steps]}, timeout_s=300)
    r = out["results"]
    return {"placed": r[0], "frames": r[1:], "out": out}
