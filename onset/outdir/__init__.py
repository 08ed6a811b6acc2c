"""Output folders: onset replaces only files it wrote itself, and never deletes anything else.

Every command that writes (``onset report``, ``onset dvds``, ``onset simulate``, ``onset sweep``)
writes into an output folder DIR through this package, which sits at the bottom of the layers
(just above ``onset.model``) so that every package can use it. The rules:

- DIR may be missing (it is created), empty, or hold the previous output of onset: the files
  listed in its manifest ``DIR/.onset-manifest.json`` (name, size, modification time, SHA-256)
  and unchanged since onset wrote them. Anything else in DIR (a file onset did not write, a file
  edited since, a sub-folder, a symbolic link) makes the command refuse with a one-line
  ``ProblemError`` naming it, before anything is computed or written: nothing is deleted.
- The manifest is data that cannot point anywhere (``onset.outdir.manifest``): every name in it
  is a plain name of an entry directly in DIR, checked before anything is moved or removed; a
  manifest that fails a check makes DIR foreign (refused, nothing touched).
- onset removes or replaces a file only when its size and SHA-256 are those it recorded, and a
  temporary folder only when it holds the marker onset wrote in it (``onset.outdir.temp``),
  never because of a name.
- One command at a time writes into DIR: the lock ``DIR/.onset-lock`` (flock) refuses a second
  one with a one-line message while the first runs.
- DIR must not be a file, lie under a file, or be unwritable or unreadable (one-line errors).
- A batch of files (a report) is first written into a marked staging folder
  ``DIR/.onset-tmp-XXXXXXXXXXXX/``; the manifest then records the new files together with a
  journal of the moves still to do (the commit point), the files are moved into DIR, the previous
  output's other files are removed and the journal is cleared. A run killed before the commit
  point leaves the previous output intact (its staging folder is removed by the next run); one
  killed after it is completed by the next run (``recover``). Nothing is ever left beside DIR.
- A command that writes files one at a time (a flow in time, a sweep's results table) opens DIR
  as an ``OutputFolder``; its writers record each write in the folder's stream log before the
  file appears (``onset.outdir.stream``), so that after a kill exactly the files holding what
  the run wrote are adopted, and a file edited after the kill is refused, never adopted.
"""

from __future__ import annotations

from .folder import (
    check_output_folder,
    commit,
    foreign_entries,
    read_manifest,
    recover,
    write_manifest,
    write_output,
)
from .manifest import FORMAT, LOCK, MANIFEST, TEMP_PREFIX, ManifestError, file_entry, is_plain_name
from .stream import OutputFolder, append_bytes, install, record, temporary_path, write_atomically
from .temp import MARKER, remove_temporaries

__all__ = [
    "FORMAT",
    "LOCK",
    "MANIFEST",
    "MARKER",
    "TEMP_PREFIX",
    "ManifestError",
    "OutputFolder",
    "append_bytes",
    "check_output_folder",
    "commit",
    "file_entry",
    "foreign_entries",
    "install",
    "is_plain_name",
    "read_manifest",
    "record",
    "recover",
    "remove_temporaries",
    "temporary_path",
    "write_atomically",
    "write_manifest",
    "write_output",
]
