"""The browser viewer's Python side: serve a scene bundle + the built viewer, render frames.

- `takigi.view.server`: `ViewerServer` serves the built viewer (viewer/dist) and one scene
  bundle on 127.0.0.1 only, refusing any path outside those two directories.
- `takigi.view.render`: `render_frames` drives headless Chromium (playwright-core, Debian
  chromium, WebGL2 through SwiftShader) to write PNG frames, deterministic for a time and seed.
- `takigi.view.cli`: the `takigi view` and `takigi render` subcommands.

Docs: docs/viewer.md.
"""

from takigi.view.server import ViewerServer, find_viewer_dist, check_bundle_dir  # noqa: F401
