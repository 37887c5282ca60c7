"""Atomic checkpoints that survive SIGKILL at any instant.

A checkpoint is a folder `<store>/step-<n>/` holding whatever the parts write into it (the DEM
scene, the fluid arrays, the abrasion sums, the loop's counters and random state).  It is
written completely, every file flushed to disk, and only then named by the pointer file
`<store>/LATEST`, which is itself replaced atomically (write a temporary file, fsync, rename).
A run killed while writing leaves a partial `step-<n>.partial/` folder that is never pointed at
and is removed by the next save, so `latest()` always names a complete checkpoint.

Each checkpoint carries a `MANIFEST.json` of its files' sizes and SHA-256 sums, written last:
`usable()` lists the complete checkpoints newest first with, for each, what is wrong with it
(a file truncated, changed or missing after the write, e.g. by a full disk or a copy gone wrong),
so that a resume can fall back to the previous good one and say why.
"""
import hashlib
import json
import os
import shutil
from pathlib import Path

MANIFEST = "MANIFEST.json"


def _sha256(path):
    digest = hashlib.sha256()
    with open(path, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _manifest(folder):
    return {str(path.relative_to(folder)): {"bytes": path.stat().st_size, "sha256": _sha256(path)}
            for path in sorted(folder.rglob("*")) if path.is_file() and path.name != MANIFEST}


def _fsync_tree(folder):
    for path in sorted(folder.rglob("*")):
        if path.is_file():
            with open(path, "rb") as handle:
                os.fsync(handle.fileno())
    _fsync_dir(folder)


def _fsync_dir(folder):
    descriptor = os.open(folder, os.O_RDONLY)
    try:
        os.fsync(descriptor)
    finally:
        os.close(descriptor)


class CheckpointStore:
    """Checkpoints of one run in `folder`; the newest `keep` complete ones are kept."""

    def __init__(self, folder, keep=2):
        if keep < 1:
            raise ValueError(f"keep must be >= 1 (got {keep})")
        self.folder = Path(folder)
        self.keep = keep

    @property
    def _pointer(self):
        return self.folder / "LATEST"

    def latest(self):
        """The newest complete checkpoint folder, or None."""
        try:
            name = self._pointer.read_text().strip()
        except FileNotFoundError:
            return None
        path = self.folder / name
        if not path.is_dir():
            raise RuntimeError(f"checkpoint pointer {self._pointer} names {name}, which is missing")
        return path

    def save(self, step, write_parts):
        """Write a checkpoint for coupling step `step`.  `write_parts(folder)` writes every part's
        files into `folder`; the checkpoint becomes visible only once all of it is on disk."""
        partial = self.begin(step)
        write_parts(partial)
        return self.commit(partial)

    def begin(self, step):
        """The (empty) folder the parts of checkpoint `step` are written into; `commit` it after."""
        self.folder.mkdir(parents=True, exist_ok=True)
        for stale in self.folder.glob("*.partial"):
            shutil.rmtree(stale)
        partial = self.folder / f"step-{step:09d}.partial"
        partial.mkdir()
        return partial

    def commit(self, partial):
        """Seal a folder from `begin`: manifest, fsync, rename, pointer, prune."""
        (partial / MANIFEST).write_text(json.dumps(_manifest(partial), indent=1) + "\n")
        _fsync_tree(partial)
        final = partial.with_name(partial.name[:-len(".partial")])
        if final.exists():              # re-saving the same step after a resume
            shutil.rmtree(final)
        partial.rename(final)
        _fsync_dir(self.folder)

        pointer_tmp = self.folder / "LATEST.tmp"
        with open(pointer_tmp, "w") as handle:
            handle.write(final.name + "\n")
            handle.flush()
            os.fsync(handle.fileno())
        pointer_tmp.replace(self._pointer)
        _fsync_dir(self.folder)

        # Keep the newest `keep` up to this step; later ones belong to an abandoned future
        # (a run restarted from an older checkpoint) and can never be resumed consistently.
        complete = self._complete()
        for old in [p for p in complete if p.name > final.name] + [p for p in complete if p.name <= final.name][:-self.keep]:
            shutil.rmtree(old)
        return final

    def _complete(self):
        return sorted(p for p in self.folder.glob("step-*") if p.is_dir() and not p.name.endswith(".partial"))

    @staticmethod
    def problem(path):
        """What is wrong with checkpoint folder `path` (None if its files are as written)."""
        try:
            manifest = json.loads((Path(path) / MANIFEST).read_text())
        except (OSError, ValueError) as err:
            return f"its manifest cannot be read ({err})"
        for name, expected in manifest.items():
            file = Path(path) / name
            if not file.is_file():
                return f"{name} is missing"
            if file.stat().st_size != expected["bytes"]:
                return f"{name} has {file.stat().st_size} bytes, {expected['bytes']} were written"
            if _sha256(file) != expected["sha256"]:
                return f"{name} differs from what was written (checksum)"
        return None

    def usable(self):
        """[(folder, problem or None)] of the complete checkpoints, the newest first (the one LATEST
        names first when it names one)."""
        complete = self._complete()[::-1]
        latest = self.latest() if self._pointer.exists() and (self.folder / self._pointer.read_text().strip()).is_dir() \
            else None
        if latest is not None:
            complete = [latest] + [p for p in complete if p != latest]
        return [(path, self.problem(path)) for path in complete]
