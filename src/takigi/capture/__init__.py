"""Captures: manifests, importers, image readers, HDR merge, observation stores.

`from_arrays` wraps data already in memory (docs/formats/capture.md).
"""

from takigi.capture.observations import Observations, from_arrays  # noqa: F401
