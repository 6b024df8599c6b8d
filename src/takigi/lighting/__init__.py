"""Lighting: panoramas to light sets, the dusk-to-night sky, and bonfires (paper section 6).

Modules: panorama (HDR I/O), sampling (median cut, lloyd_sh), lightset (file format),
error (against the exact pixel sum), sh (SH9 irradiance), sun (solar position), moon
(lunar position), sky (atmosphere model and time series), fire (kagaribi flicker and
lights), cli. Docs: docs/lighting.md, docs/formats/lights.md.
"""
