"""Safe extraction of FMU and SSP archives (zip files from anywhere).

An archive is untrusted input until it is unpacked.  :func:`safe_extract`
refuses, before writing anything:

* member names that are absolute (``/etc/x``, ``C:\\x``, ``\\\\server\\x``),
  that climb out (a ``..`` component), that hold a NUL or a backslash (a
  Windows separator: ``..\\evil``), or that are empty;
* symbolic links (zip entries whose Unix mode is a link; Python's zipfile
  would write them as regular files, but an archive that holds one is
  either made on purpose to escape or not an FMU anyway) and other special
  files (devices, FIFOs);
* two members that land on the same path (also when only the case differs,
  which collides on case-insensitive file systems);
* more than ``max_members`` members, or more than ``max_bytes`` in total
  once uncompressed (a zip bomb) - counted from what is actually
  decompressed, not from what the headers claim;
* a file that is not a zip archive, or a corrupt one (bad CRC, truncated):
  :class:`ArchiveError` naming the archive and the member.

Then every member is written below the destination folder, which must be
empty or not exist yet, and is checked once more after resolving the path
(``os.path.realpath``).  Nothing in an archive is run or evaluated here; an
FMU's binary is of course code, run later by the master: only run FMUs you
trust.
"""

from __future__ import annotations

import os
import stat
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from . import tempdirs

#: Largest total uncompressed size of one archive [bytes].  Our FMUs are ~0.3 MB;
#: an FMU with a bundled runtime can be a few hundred MB.
MAX_BYTES = 2 * 1024**3
MAX_MEMBERS = 100_000
_CHUNK = 1 << 20


class ArchiveError(ValueError):
    """An archive is corrupt or unsafe to extract; the message names the archive and the member."""


def _check_name(archive: str, name: str) -> PurePosixPath:
    if not name or "\x00" in name:
        raise ArchiveError(f"{archive}: member {name!r} has an empty name or holds a NUL character")
    if "\\" in name:
        raise ArchiveError(f"{archive}: member {name!r} holds a backslash (a Windows path separator); refused")
    if name.startswith("/") or (len(name) > 1 and name[1] == ":"):
        raise ArchiveError(f"{archive}: member {name!r} has an absolute path; refused")
    path = PurePosixPath(name)
    if ".." in path.parts:
        raise ArchiveError(f"{archive}: member {name!r} climbs out of the extraction folder ('..'); refused")
    return path


def check_archive(path, max_bytes: int = MAX_BYTES, max_members: int = MAX_MEMBERS) -> list:
    """The members of a zip archive that is safe to extract (raises :class:`ArchiveError` otherwise)."""
    archive = str(path)
    try:
        zf = zipfile.ZipFile(path)
    except FileNotFoundError:
        raise ArchiveError(f"{archive}: no such file") from None
    except IsADirectoryError:
        raise ArchiveError(f"{archive}: is a folder, not an archive") from None
    except zipfile.BadZipFile as err:
        raise ArchiveError(f"{archive}: not a zip archive, or a corrupt one ({err})") from None
    except OSError as err:
        raise ArchiveError(f"{archive}: cannot be read ({err.strerror or err})") from None
    with zf:
        infos = zf.infolist()
    if len(infos) > max_members:
        raise ArchiveError(f"{archive}: {len(infos)} members, more than the {max_members} allowed")
    seen = {}
    declared = 0
    for info in infos:
        _check_name(archive, info.filename)
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise ArchiveError(f"{archive}: member {info.filename!r} is a symbolic link; refused")
        if mode and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)) and stat.S_IFMT(mode):
            raise ArchiveError(f"{archive}: member {info.filename!r} is a special file (mode {oct(mode)}); refused")
        key = info.filename.rstrip("/").lower()
        if key in seen:
            raise ArchiveError(f"{archive}: members {seen[key]!r} and {info.filename!r} land on the same path; refused")
        seen[key] = info.filename
        declared += info.file_size
    if declared > max_bytes:
        raise ArchiveError(f"{archive}: {declared} bytes once uncompressed, more than the limit of {max_bytes}")
    return infos


def safe_extract(path, dest, max_bytes: int = MAX_BYTES, max_members: int = MAX_MEMBERS) -> Path:
    """Extract the zip archive ``path`` into ``dest`` (empty or new) after :func:`check_archive`; returns ``dest``."""
    archive = str(path)
    infos = check_archive(path, max_bytes, max_members)
    dest = Path(dest)
    dest.mkdir(parents=True, exist_ok=True)
    if any(dest.iterdir()):
        raise ArchiveError(f"{archive}: the extraction folder {dest} is not empty")
    root = os.path.realpath(dest)
    written = 0
    try:
        with zipfile.ZipFile(path) as zf:
            for info in infos:
                target = os.path.realpath(os.path.join(root, *PurePosixPath(info.filename).parts))
                if os.path.commonpath([root, target]) != root:
                    raise ArchiveError(f"{archive}: member {info.filename!r} would be written outside {dest}; refused")
                if info.is_dir():
                    os.makedirs(target, exist_ok=True)
                    continue
                os.makedirs(os.path.dirname(target), exist_ok=True)
                with zf.open(info) as src, open(target, "xb") as out:
                    while True:
                        chunk = src.read(_CHUNK)
                        if not chunk:
                            break
                        written += len(chunk)
                        if written > max_bytes:
                            raise ArchiveError(f"{archive}: more than {max_bytes} bytes once uncompressed; refused")
                        out.write(chunk)
                mode = (info.external_attr >> 16) & 0o777
                if mode & 0o111:
                    os.chmod(target, 0o755)
    except (zipfile.BadZipFile, zlib.error, EOFError, zipfile.LargeZipFile, NotImplementedError) as err:
        raise ArchiveError(f"{archive}: corrupt archive ({type(err).__name__}: {err})") from None
    except OSError as err:
        if isinstance(err, FileExistsError):
            raise ArchiveError(f"{archive}: member {err.filename} is written twice; refused") from None
        raise ArchiveError(f"{archive}: extraction failed ({err})") from None
    return dest


def extract_fmu(path) -> str:
    """Extract an FMU into a new temporary folder (safely); returns the folder, as fmpy's ``extract`` does.

    The folder (``auvsync_fmu_*``) belongs to this process: it is removed when the process ends
    (:mod:`orchestrator.tempdirs`), not before, since the FMU's binary is loaded from it.
    """
    folder = tempdirs.make("auvsync_fmu_")
    try:
        safe_extract(path, folder)
    except BaseException:
        tempdirs.forget(folder)
        raise
    return folder
