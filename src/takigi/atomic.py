"""Atomic outputs: nothing half-written is ever left looking complete.

Files are written to a temporary sibling and moved into place with os.replace (atomic on
POSIX within one filesystem). Directory outputs (zarr stores, bundles) are built in
`<name>.partial/` and renamed when complete; a job that resumes finds the `.partial`
directory and continues from what it holds (each stage documents how).

Replacing an existing directory output is where a user's files could be lost, so
`check_output` (called before the work starts, and again by `commit_dir`) lets takigi
replace only its own outputs: a directory whose own metadata file carries the takigi
format tag of its kind (`OutputKind`; docs/architecture.md, "takigi outputs").
"""

from __future__ import annotations

import contextlib
import errno
import json
import os
import shutil
import stat
import tempfile
from dataclasses import dataclass
from pathlib import Path

from takigi.errors import InputError, TakigiError

# OSErrors of writing that the user fixes on their side (disk full, read-only, no permission)
_WRITE_ERRNOS = {errno.ENOSPC: "no space left on the device", errno.EDQUOT: "the disk quota is exceeded",
                 errno.EROFS: "the filesystem is read-only", errno.EACCES: "permission denied",
                 errno.EPERM: "operation not permitted"}


def write_error(path: str | os.PathLike, exc: OSError) -> TakigiError | None:
    """The one-line TakigiError for an OSError met while writing the output `path` (None
    for an OSError that is not a disk-full / read-only / permission error): it names the
    output and says what to free or fix."""
    why = _WRITE_ERRNOS.get(exc.errno)
    if why is None:
        return None
    where = Path(path).parent if Path(path).parent != Path("") else Path(".")
    if exc.errno in (errno.ENOSPC, errno.EDQUOT):
        todo = (f"free space on the disk holding {where} (a takigi output of this kind can be large; delete old "
                "outputs or *.partial folders you no longer resume) or choose an output on another disk, "
                "then run again (an interrupted job resumes)")
    elif exc.errno == errno.EROFS:
        todo = f"{where} is on a read-only disk: choose an output path on a writable disk"
    else:
        todo = f"make {where} writable for you (chmod/chown) or choose another output path"
    return TakigiError(f"{os.fspath(path)}: cannot write the output: {why}; {todo}")


@contextlib.contextmanager
def writing(path: str | os.PathLike):
    """Turn a disk-full / read-only / permission OSError raised inside into `write_error`'s
    one-line TakigiError naming the output `path`; other errors pass unchanged."""
    try:
        yield
    except OSError as exc:
        err = write_error(path, exc)
        if err is None:
            raise
        raise err from None


def _temporary_beside(path: Path, suffix: str) -> tuple[int, str]:
    """tempfile.mkstemp in path's folder, creating the folder only if that fails (a
    simulated capture writes thousands of files into folders that exist: a mkdir each
    would be one more system call per file)."""
    try:
        return tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)
    except OSError:     # the folder is missing (or mkdir below says what else is wrong)
        path.parent.mkdir(parents=True, exist_ok=True)
        return tempfile.mkstemp(prefix=f".{path.name}.", suffix=suffix, dir=path.parent)


@contextlib.contextmanager
def atomic_file(path: str | os.PathLike, suffix: str | None = None):
    """Yield a temporary path beside `path`; on success move it onto `path`.

    The temporary keeps `path`'s extension (or `suffix`) so format-sniffing writers work.
    """
    path = Path(path)
    with writing(path):
        fd, tmp = _temporary_beside(path, suffix or "".join(path.suffixes) or ".tmp")
        os.close(fd)
    try:
        yield Path(tmp)
        with writing(path):
            os.replace(tmp, path)
    except BaseException as exc:
        with contextlib.suppress(FileNotFoundError):
            os.unlink(tmp)
        # a write into the temporary that failed for lack of space or permission (the
        # writer's own OSError; one naming another file, an input, passes unchanged)
        if isinstance(exc, OSError) and (exc.filename is None or (isinstance(exc.filename, str)
                                                                   and Path(exc.filename).parent == path.parent)):
            err = write_error(path, exc)
            if err is not None:
                raise err from None
        raise


def write_bytes_atomic(path: str | os.PathLike, data: bytes) -> None:
    with atomic_file(path) as tmp:
        Path(tmp).write_bytes(data)


def write_text_atomic(path: str | os.PathLike, text: str) -> None:
    write_bytes_atomic(path, text.encode("utf-8"))


def partial_dir(path: str | os.PathLike) -> Path:
    """The in-progress directory for a directory output `path`."""
    path = Path(path)
    return path.with_name(path.name + ".partial")


def commit_dir(path: str | os.PathLike, kind: "OutputKind | None" = None, force: bool = False) -> Path:
    """Move `<path>.partial` onto `path`, replacing an older complete `path` only where
    `check_output` allows it (a takigi output of the same kind, an empty folder; another
    kind with `force`). Without `kind` (callers not yet naming theirs) the old output is
    replaced unchecked."""
    path = Path(path)
    part = partial_dir(path)
    if kind is not None:
        check_output(path, kind, force=force)
    with writing(path):
        return _commit_dir(path, part)


def _commit_dir(path: Path, part: Path) -> Path:
    if path.exists() or path.is_symlink():
        # moved aside under a fresh hidden name (never a fixed `<path>.old`, which could be
        # a folder of the user's), then deleted
        old = Path(tempfile.mkdtemp(prefix=f".{path.name}.old-", dir=path.parent))
        os.rmdir(old)
        os.replace(path, old)
        os.replace(part, path)
        if old.is_symlink() or not old.is_dir():
            old.unlink()
        else:
            shutil.rmtree(old, ignore_errors=True)
    else:
        os.replace(part, path)
    return path


# --- Which directories takigi may replace (docs/architecture.md, "takigi outputs") -------------

@dataclass(frozen=True)
class OutputKind:
    """A kind of directory output, recognised by its own metadata file's takigi format tag.

    marker: the file inside the output that carries the tag (a JSON file's "format", a
    zarr.json's attributes.format, an EXR header's takigi_format); tag: its value."""
    name: str
    marker: str
    tag: str


OBSERVATION_STORE = OutputKind("observation store", "zarr.json", "takigi.observations")
MATERIAL = OutputKind("material", "material.exr", "takigi-material-1")
BTF_STORE = OutputKind("BTF store", "zarr.json", "takigi-btf")
BTF_WEB = OutputKind("web BTF export", "btf.json", "takigi-btf-web")
SIMULATION = OutputKind("simulated capture", "simulation.json", "takigi.simulation")
BUNDLE = OutputKind("scene bundle", "bundle.json", "takigi-bundle")
FRAMES = OutputKind("rendered frame sequence", "frames.json", "takigi-frames")
KINDS = (OBSERVATION_STORE, MATERIAL, BTF_STORE, BTF_WEB, SIMULATION, BUNDLE, FRAMES)


def _tag(path: Path, marker: str) -> str | None:
    """The takigi format tag in `path/marker`, or None (absent, unreadable, not takigi's)."""
    f = path / marker
    if not f.is_file():
        return None
    try:
        if marker.endswith(".exr"):
            import OpenEXR
            tag = OpenEXR.File(str(f), header_only=True).header().get("takigi_format")
            return tag.decode() if isinstance(tag, bytes) else tag
        if f.stat().st_size > 16 * 2 ** 20:     # a metadata file, not data: do not read a huge one
            return None
        doc = json.loads(f.read_text())
        if not isinstance(doc, dict):
            return None
        attrs = doc.get("attributes")
        tag = attrs.get("format") if isinstance(attrs, dict) and "format" in attrs else doc.get("format")
        return tag if isinstance(tag, str) else None
    except Exception:   # unreadable or damaged: not recognisably takigi's
        return None


def output_kind(path: str | os.PathLike) -> OutputKind | None:
    """The kind of takigi output the directory `path` holds, or None (not takigi's)."""
    path = Path(path)
    if not path.is_dir():
        return None
    for kind in KINDS:
        if _tag(path, kind.marker) == kind.tag:
            return kind
    return None


class PathResolver:
    """os.path.realpath for many paths in few folders (a capture's thousands of images):
    each folder is resolved once, and a path's own last component costs one lstat, which
    tells whether it is a symlink (then the whole path goes through realpath) and, for a
    file that is not one, is also its stat (`resolve_stat`)."""

    def __init__(self):
        self._folders: dict[str, str] = {}

    def resolve_stat(self, path) -> tuple[str, os.stat_result | None]:
        """(os.path.realpath(path), the os.stat of the resolved file or None if it has none)."""
        path = os.fspath(path)
        folder, name = os.path.split(path)
        if name in ("", ".", ".."):
            return self._resolve_whole(path)
        real_folder = self._folders.get(folder)
        if real_folder is None:
            real_folder = self._folders[folder] = os.path.realpath(folder or os.curdir)
        real = os.path.join(real_folder, name)
        try:
            st = os.lstat(real)
        except OSError:      # realpath too takes a path it cannot lstat as it is
            return real, None
        if stat.S_ISLNK(st.st_mode):
            return self._resolve_whole(path)
        return real, st

    def resolve(self, path) -> str:
        return self.resolve_stat(path)[0]

    @staticmethod
    def _resolve_whole(path: str) -> tuple[str, os.stat_result | None]:
        real = os.path.realpath(path)
        try:
            return real, os.stat(real)
        except OSError:
            return real, None


def _inside(child: str, folder: str) -> bool:
    """Whether the resolved path `child` lies strictly inside the resolved folder `folder`."""
    prefix = folder if folder.endswith(os.sep) else folder + os.sep
    return child != folder and child.startswith(prefix)


def check_against_inputs(path: str | os.PathLike, inputs=()) -> None:
    """Refuse an output equal to an input, holding one, or inside one (a directory input),
    comparing the paths with every symlink resolved."""
    path = Path(path)
    resolver = PathResolver()
    out = resolver.resolve(path)
    for inp in inputs:
        if inp is None:
            continue
        i = resolver.resolve(inp)
        if i == out:
            raise InputError(f"the output is the input {inp}; choose another output path", path=path)
        if _inside(i, out):
            raise InputError(f"the output would replace a folder holding the input {inp}; choose an output "
                             "path outside the inputs", path=path)
        if _inside(out, i):
            raise InputError(f"the output is inside the input {inp}; choose an output path outside it",
                             path=path)


def check_output(path: str | os.PathLike, kind: OutputKind | None, inputs=(), force: bool = False) -> None:
    """Refuse an output path whose writing would destroy what takigi did not write.

    - an output equal to an input, holding an input, or inside an input is refused;
    - an existing file, or a non-empty directory that is not a takigi output, is refused
      always (`force` does not change that: takigi replaces only its own outputs);
    - an existing takigi output of another kind is refused unless `force`;
    - a missing path, an empty directory, or a takigi output of the same kind is fine
      (a rerun replaces it). kind None: any takigi output may be replaced."""
    path = Path(path)
    check_against_inputs(path, inputs)
    if not (path.exists() or path.is_symlink()):
        return
    what = f"a {kind.name}" if kind is not None else "a takigi output"
    if not path.is_dir():
        raise InputError(f"exists and is a file; takigi writes {what} (a directory) here only where nothing "
                         "of yours is: move the file away or choose another output path", path=path)
    try:
        empty = next(path.iterdir(), None) is None
    except OSError as exc:
        raise InputError(f"cannot list the existing output ({exc.strerror})", path=path) from None
    if empty:
        return
    found = output_kind(path)
    if found is None:
        raise InputError(f"exists and is not a takigi output (takigi recognises its outputs by their own "
                         f"metadata file with a takigi format tag); takigi replaces only its own outputs, "
                         f"even with --force: move the folder away or choose another output path", path=path)
    if kind is not None and found != kind and not force:
        raise InputError(f"holds a takigi {found.name}, not {what}; pass --force to replace it, or choose "
                         "another output path", path=path)


# --- Which files takigi may replace -----------------------------------------------------

def _json_format(path: Path) -> str | None:
    """A small JSON file's top-level "format" tag, or None."""
    try:
        if path.stat().st_size > 16 * 2 ** 20:
            return None
        doc = json.loads(path.read_text())
    except Exception:      # unreadable, not JSON: not takigi's
        return None
    return doc.get("format") if isinstance(doc, dict) and isinstance(doc.get("format"), str) else None


def _npz_format(path: Path) -> str | None:
    """The "format" of an .npz's JSON `meta` member (takigi's bakes and clips), or None."""
    import zipfile
    try:
        with zipfile.ZipFile(path) as z:
            import numpy as np
            with z.open("meta.npy") as f:
                meta = np.lib.format.read_array(f, allow_pickle=False)
        doc = json.loads(str(meta))
    except Exception:      # not a zip, no meta, not JSON: not takigi's
        return None
    return doc.get("format") if isinstance(doc, dict) and isinstance(doc.get("format"), str) else None


def _glb_generator(path: Path) -> str:
    """asset.generator of a binary glTF (.glb: 12-byte header, then the JSON chunk), or ''."""
    import struct
    try:
        with open(path, "rb") as f:
            head = f.read(20)
            if len(head) < 20 or head[:4] != b"glTF":
                return ""
            n, kind = struct.unpack("<I4s", head[12:20])
            if kind != b"JSON" or n > 64 * 2 ** 20:
                return ""
            doc = json.loads(f.read(n))
        gen = doc.get("asset", {}).get("generator", "")
        return gen if isinstance(gen, str) else ""
    except Exception:      # not a glb: not takigi's
        return ""


def _usd_by_takigi(path: Path) -> bool:
    """A USD layer takigi's exporter wrote: it carries the primvar `takigi_tangent_w`."""
    try:
        from pxr import Sdf
        layer = Sdf.Layer.FindOrOpen(str(path))
        return layer is not None and "takigi_tangent_w" in layer.ExportToString()
    except Exception:      # not a USD layer (or no usd-core): not recognisably takigi's
        return False


@dataclass(frozen=True)
class FileKind:
    """A kind of single-file output and how to recognise one takigi wrote (its mark inside)."""
    name: str
    ours: object      # callable(Path) -> bool


MATERIAL_SET_FILE = FileKind("material set", lambda p: _json_format(p) == "takigi-material-set")
CLOTH_BAKE_FILE = FileKind("cloth bake", lambda p: _npz_format(p) == "takigi-cloth-bake")
GLB_EXPORT = FileKind("glTF export", lambda p: _glb_generator(p).startswith("takigi"))
USD_EXPORT = FileKind("USD export", _usd_by_takigi)


def _rendered_by_takigi(path: Path) -> bool:
    from takigi.pngtext import png_software
    return png_software(path).startswith("takigi")


RENDER_FRAME = FileKind("rendered frame", _rendered_by_takigi)     # its PNG tEXt "Software: takigi render"


def check_output_file(path: str | os.PathLike, kind: FileKind, inputs=()) -> None:
    """Refuse a file output whose writing would destroy what takigi did not write: an output
    equal to, holding or inside an input; a directory; an existing file that is not a
    `kind` file takigi wrote (recognised by its own mark: a format tag, a glTF generator).
    A missing path or takigi's own earlier output of the kind is fine (a rerun replaces it)."""
    path = Path(path)
    check_against_inputs(path, inputs)
    if path.is_dir():
        raise InputError(f"is a directory; give the {kind.name}'s file name", path=path)
    if (path.exists() or path.is_symlink()) and not kind.ours(path):
        raise InputError(f"exists and is not a {kind.name} takigi wrote (takigi recognises its files by their "
                         "own mark); takigi replaces only its own outputs: move the file away or choose another "
                         "output path", path=path)

