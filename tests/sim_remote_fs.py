"""`simremote://`: a folder on the local disk that the store layer must treat like object storage (fsspec says it
is not a local filesystem), so the in-place commit, the lease lock and the object-folder mirrors are exercised with
real processes (Dask workers, killed or paused writers), which a `memory://` root (visible to one process only)
cannot do."""

from __future__ import annotations

from typing import Any

from fsspec.implementations.local import LocalFileSystem
from upath import UPath

PROTOCOL = "simremote"


class SimRemoteFS(LocalFileSystem):
    protocol = (PROTOCOL,)
    local_file = False

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("auto_mkdir", True)  # like object storage: writing a key needs no directory first
        super().__init__(*args, **kwargs)

    @classmethod
    def _strip_protocol(cls, path: Any) -> str:
        text = str(path)
        if text.startswith(f"{PROTOCOL}://"):
            text = text[len(PROTOCOL) + 3:]
        return str(super()._strip_protocol(text))

    def unstrip_protocol(self, name: str) -> str:
        return f"{PROTOCOL}://{self._strip_protocol(name)}"


class SimRemotePath(UPath):
    """The `UPath` of a `simremote://` location (importable, so it pickles to Dask workers)."""


def register() -> None:
    """Make `simremote://` known to fsspec and universal_pathlib in this process (call it in every Dask worker too)."""
    import fsspec
    from upath.registry import get_upath_class, register_implementation

    fsspec.register_implementation(PROTOCOL, SimRemoteFS, clobber=True)
    register_implementation(PROTOCOL, SimRemotePath, clobber=True)
    get_upath_class.cache_clear()


LUIGI_RUN = ("import sys, sim_remote_fs; sim_remote_fs.register(); import luigi.cmdline; "
             "luigi.cmdline.luigi_run(sys.argv[1:])")
"""`python -c LUIGI_RUN --module tasks ...`: the `luigi` command (its entry point, `luigi.cmdline.luigi_run`) in a
process that knows `simremote://` (Luigi's worker processes fork from it and know it too)"""
