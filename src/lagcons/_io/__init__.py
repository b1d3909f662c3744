"""Writing files without losing anyone's: atomic files, and output folders lagcons owns.

Two rules, used by every function and command that writes:

* **A file path** (``Trajectory.save(path)``, ``export_html(..., path)``) is
  written atomically: into a temporary file beside it, flushed, then renamed
  over it, so the file is complete or untouched. The path may name a new file
  or an existing regular file (which is replaced, as ``open(path, "w")``
  would); a directory, a symbolic link, or a path under a regular file is
  refused. Missing parent folders are created.
* **A folder** (``lagcons run --out DIR``, ``save_run_figures(traj, DIR)``)
  is written with a manifest, ``.lagcons-manifest.json``, that lists the files
  lagcons wrote there with their sizes and SHA-256. An existing folder is
  written into only when it is empty or carries a manifest. A file counts as
  lagcons's only when the manifest lists it, its name is one the writer writes,
  and its size and SHA-256 are those listed: only such files are replaced or
  removed. Anything else (a file the manifest does not list, or one changed
  since) is the user's: it is kept, and a write that would replace it is
  refused before it starts, naming it, unless ``force=True`` (``--force``),
  which replaces files of the output's names (never a folder) and keeps the
  rest. A folder without a manifest that holds anything is refused unless
  ``force``. An edited manifest that lists a user's file under a name lagcons
  writes, with that file's true hash, makes it lagcons's: the manifest is the
  record of what lagcons wrote.

**All at once or not at all.** The new output is written into a staging folder
beside the folder, ``.NAME.XXXXXXXX.lagcons-tmp``; the user's entries are
carried into it (hard links for files and links, a rename for subfolders),
never copied, replaced or removed; then one ``renameat2(RENAME_EXCHANGE)``
swaps the staging folder and the folder. Any observer sees either the old,
manifest-consistent folder or the complete new one. A failure before the swap
(a file that cannot be carried, an immutable file to replace, a full disk, a
refused check) undoes what was carried and leaves the folder untouched; after
the swap only the old lagcons files are removed. The folder is a new directory
afterwards: a shell whose working folder it was must ``cd`` into it again.

**One writer at a time.** A process writing a folder holds an exclusive lock
(``flock``) on ``.NAME.lagcons-lock`` beside it from the staging folder's
creation to the swap; another writer of the same folder is refused at once.

Signals: the operations that move files into place run with SIGINT, SIGTERM
and SIGHUP blocked (:func:`signals_held`), so an interrupted command leaves its
output complete or untouched, never half-moved.

Each staging folder records its owner (process, host, boot) and, once it starts
moving files, what it carried and what it wrote, in an owner record beside it (its
name + ``.owner``). A process killed outright (SIGKILL, power loss) cannot clean
up; the next write to the same folder finds staging folders whose owner is
provably gone (same host, and a process that no longer exists or a machine
rebooted since), returns the user's entries they hold to the folder, and removes
them. A staging folder without a readable owner record is left alone. A folder a
process is itself staging into is written directly (no staging folder of a staging
folder).

The modules, each name defined in one of them: :mod:`~lagcons._io.atomic` (file
paths written atomically), :mod:`~lagcons._io.signals` (stop signals deferred or
held), :mod:`~lagcons._io.fs` (file-system primitives), :mod:`~lagcons._io.staging`
(staging folders, owner records, private folders), :mod:`~lagcons._io.lock`
(:class:`FolderLock`), :mod:`~lagcons._io.output_folder` (:class:`OutputFolder`).
"""

from __future__ import annotations

# The private names below are re-exported for the tests that read them; a test that
# replaces a helper patches it in the module that looks it up (lagcons._io.fs._exchange).
from .atomic import _digest as _digest
from .atomic import _umask as _umask
from .atomic import atomic_write, atomic_write_text, check_file_target
from .lock import FolderLock
from .output_folder import MANIFEST, OutputFolder
from .signals import defer as defer
from .signals import deferring as deferring
from .signals import signals_deferred, signals_held
from .staging import _STAGING_SUFFIX as _STAGING_SUFFIX
from .staging import _boot_id as _boot_id
from .staging import _write_record as _write_record
from .staging import private_folder, remove_private_folder

__all__ = [
    "MANIFEST",
    "FolderLock",
    "OutputFolder",
    "atomic_write",
    "atomic_write_text",
    "check_file_target",
    "private_folder",
    "remove_private_folder",
    "signals_deferred",
    "signals_held",
]
