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
* two members that land on the same path: compared by their normalised
  path parts (``a//b``, ``a/./b`` and ``a/b`` are one path), also when only
  the case differs (which collides on case-insensitive file systems), and a
  file where another member needs a folder (a file ``d`` next to ``d/e``);
* more than ``max_members`` members, more than ``max_bytes`` in total once
  uncompressed, or a member (or the whole archive) that expands more than
  ``max_ratio`` times (a zip bomb) - checked on the headers first, then
  counted from what is actually decompressed, so lying headers do not help;
* a file that is not a zip archive, or a corrupt one (bad CRC, truncated):
  :class:`ArchiveError` naming the archive and the member.

Then every member is written below the destination folder, which must be
empty or not exist yet, and is checked once more after resolving the path
(``os.path.realpath``).  Nothing in an archive is run or evaluated here; an
FMU's binary is of course code, run later by the master: only run FMUs you
trust.
"""

from __future__ import annotations

import math
import os
import stat
import unicodedata
import zipfile
import zlib
from pathlib import Path, PurePosixPath

from ..common import tempdirs

#: Largest total uncompressed size of one archive [bytes]: 512 MiB.  Our FMUs are ~0.9 MB
#: uncompressed; an FMU that bundles its own runtime is larger (numpy and scipy alone take
#: 216 MB installed here), so 512 MiB leaves room for one.  Each FMU is extracted into the
#: temporary folder, so this bounds what one archive puts there (was 2 GiB).
MAX_BYTES = 512 * 1024**2
#: Largest expansion of a member, and of the whole archive (its uncompressed bytes over the
#: archive's file size): 100:1.  Deflate reaches about 1030:1 at most (long runs of one byte),
#: which is what zip bombs use; FMU content stays far below (ours: 3:1 overall, 11:1 for the
#: most repetitive member, the sync FMU's model description).  100:1 is also Apache POI's
#: default (ZipSecureFile, whose users met it with very repetitive spreadsheet XML: an FMU that
#: legitimately needs more says so in the error, and AUVSYNC_ARCHIVE_MAX_RATIO raises the limit).
#: Only checked above GRACE_BYTES: a small member or archive cannot fill a disk, whatever its ratio.
MAX_RATIO = 100.0
GRACE_BYTES = 1024**2
MAX_MEMBERS = 100_000
#: the environment variables that change MAX_BYTES (in MiB) and MAX_RATIO for every extraction
MAX_MB_ENV = "AUVSYNC_ARCHIVE_MAX_MB"
MAX_RATIO_ENV = "AUVSYNC_ARCHIVE_MAX_RATIO"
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
    if not path.parts:
        raise ArchiveError(f"{archive}: member {name!r} names the extraction folder itself, not a file in it; refused")
    return path


def _key(path: PurePosixPath) -> tuple:
    """Where a member lands, as a file system that ignores case (and Unicode normalisation) sees it."""
    return tuple(unicodedata.normalize("NFC", part).casefold() for part in path.parts)


def _limit(value, env: str, default, scale=1):
    """An explicit limit, else the environment variable ``env`` (times ``scale``), else the default."""
    if value is not None:
        return value
    text = os.environ.get(env)
    if not text:
        return default
    try:
        number = float(text)
    except ValueError:
        number = math.nan
    if not (math.isfinite(number) and number > 0):
        raise ArchiveError(f"{env}={text!r}: must be a number > 0")
    return number * scale


def limits(max_bytes=None, max_ratio=None) -> tuple:
    """(max_bytes, max_ratio): the ones given, else from AUVSYNC_ARCHIVE_MAX_MB and AUVSYNC_ARCHIVE_MAX_RATIO, else the defaults."""
    return int(_limit(max_bytes, MAX_MB_ENV, MAX_BYTES, 1024**2)), float(_limit(max_ratio, MAX_RATIO_ENV, MAX_RATIO))


def _too_expanded(size: int, compressed: int, max_ratio: float) -> bool:
    return size > GRACE_BYTES and size > max_ratio * compressed


def check_archive(path, max_bytes: int | None = None, max_members: int = MAX_MEMBERS, max_ratio: float | None = None) -> list:
    """The members of a zip archive that is safe to extract (raises :class:`ArchiveError` otherwise).

    ``max_bytes`` and ``max_ratio`` default to :func:`limits` (MAX_BYTES, MAX_RATIO or the environment's).
    """
    archive = str(path)
    max_bytes, max_ratio = limits(max_bytes, max_ratio)
    try:
        zf = zipfile.ZipFile(path)
        size = os.stat(path).st_size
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
    seen = {}  # where each member lands -> its name
    folders = {}  # every folder a member needs (its parents; a folder member itself) -> the first member that needs it
    declared = 0
    for info in infos:
        key = _key(_check_name(archive, info.filename))
        mode = info.external_attr >> 16
        if stat.S_ISLNK(mode):
            raise ArchiveError(f"{archive}: member {info.filename!r} is a symbolic link; refused")
        if mode and not (stat.S_ISREG(mode) or stat.S_ISDIR(mode)) and stat.S_IFMT(mode):
            raise ArchiveError(f"{archive}: member {info.filename!r} is a special file (mode {oct(mode)}); refused")
        if key in seen:
            raise ArchiveError(f"{archive}: members {seen[key]!r} and {info.filename!r} land on the same path; refused")
        seen[key] = info.filename
        for n in range(1, len(key) + info.is_dir()):
            folders.setdefault(key[:n], info.filename)
        declared += info.file_size
    for key, name in seen.items():
        if not name.endswith("/") and key in folders:
            raise ArchiveError(f"{archive}: member {name!r} is a file, but member {folders[key]!r} needs a folder there; refused")
    if declared > max_bytes:
        raise ArchiveError(f"{archive}: {declared} bytes once uncompressed, more than the limit of {max_bytes} ({MAX_MB_ENV} raises it)")
    for info in infos:
        if _too_expanded(info.file_size, info.compress_size, max_ratio):
            raise ArchiveError(f"{archive}: member {info.filename!r} expands {info.compress_size} bytes to {info.file_size} "
                               f"({_ratio(info.file_size, info.compress_size)}), more than the limit of {max_ratio:g}:1 ({MAX_RATIO_ENV} raises it); refused")
    if _too_expanded(declared, size, max_ratio):
        raise ArchiveError(f"{archive}: {size} bytes expand to {declared} ({_ratio(declared, size)}), "
                           f"more than the limit of {max_ratio:g}:1 ({MAX_RATIO_ENV} raises it); refused")
    return infos


def _ratio(size: int, compressed: int) -> str:
    return f"{size / compressed:.0f}:1" if compressed else "from nothing"


def safe_extract(path, dest, max_bytes: int | None = None, max_members: int = MAX_MEMBERS, max_ratio: float | None = None) -> Path:
    """Extract the zip archive ``path`` into ``dest`` (empty or new) after :func:`check_archive`; returns ``dest``."""
    archive = str(path)
    max_bytes, max_ratio = limits(max_bytes, max_ratio)
    infos = check_archive(path, max_bytes, max_members, max_ratio)
    size = os.stat(path).st_size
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
                member = 0
                with zf.open(info) as src, open(target, "xb") as out:
                    while True:
                        chunk = src.read(_CHUNK)
                        if not chunk:
                            break
                        written += len(chunk)
                        member += len(chunk)
                        if written > max_bytes:
                            raise ArchiveError(f"{archive}: more than {max_bytes} bytes once uncompressed; refused")
                        if _too_expanded(member, info.compress_size, max_ratio) or _too_expanded(written, size, max_ratio):
                            raise ArchiveError(f"{archive}: member {info.filename!r} expands more than the limit of {max_ratio:g}:1 ({MAX_RATIO_ENV} raises it) "
                                               "(more than its header says); refused")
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
    (:mod:`auvsync_orchestrator.common.tempdirs`), not before, since the FMU's binary is loaded from it.
    """
    folder = tempdirs.make("auvsync_fmu_")
    try:
        safe_extract(path, folder)
    except BaseException:
        tempdirs.forget(folder)
        raise
    return folder
