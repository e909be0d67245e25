"""The rig's DBC: loading it (a file, or a packaged profile's short name), and the lookups every module makes in it.

The DBC is the wire contract: layouts, ranges, cycle times (``GenMsgCycleTime`` [ms]), E2E and SecOC declarations.
:func:`load_dbc` records the file it read on the returned database (attribute :data:`DBC_PATH_ATTRIBUTE`, read
back with :func:`dbc_path`), so DBC errors raised later (unknown message, missing cycle time, bad E2E layout)
read ``DBC file <path>: ...`` (:func:`dbc_label`).
"""
from __future__ import annotations

from pathlib import Path

import cantools
from cantools.database.can import Database, Message

from hil.errors import HilError

# Name of the attribute load_dbc sets on the cantools Database: the Path it was read from.
DBC_PATH_ATTRIBUTE = "hil_dbc_path"


def default_dbc_path() -> Path:
    """The rig's ``brake_hil.dbc``, shipped inside the package as ``hil.dbc`` (importlib.resources).

    The build maps the package ``hil.dbc`` to the repository's top-level ``dbc/`` folder
    (pyproject ``package-dir``). setuptools' editable finder cannot import a sub-package that
    lies outside its parent and has no ``__init__.py``, so an editable install (and a bare
    checkout) reads the same file from ``dbc/`` beside the ``hil`` package.
    """
    from importlib import resources

    try:
        shipped = resources.files("hil.dbc") / "brake_hil.dbc"
    except ModuleNotFoundError:
        return Path(__file__).resolve().parents[2] / "dbc" / "brake_hil.dbc"
    if isinstance(shipped, Path):
        return shipped
    import atexit
    import contextlib

    extracted = contextlib.ExitStack()  # a zipped install: a temporary copy, removed at exit
    atexit.register(extracted.close)
    return extracted.enter_context(resources.as_file(shipped))


# short names of the packaged profiles for --dbc (a file of that name in the working folder wins)
DBC_PROFILES = {"classical": "brake_hil.dbc", "fd": "brake_hil_fd.dbc"}


def resolve_dbc(path: Path | str | None) -> Path | str | None:
    """``path`` as given, or the packaged DBC of a profile name (``classical``, ``fd``) that is no file here."""
    if path is not None and str(path) in DBC_PROFILES and not Path(path).exists():
        return default_dbc_path().with_name(DBC_PROFILES[str(path)])
    return path


def load_dbc(path: Path | str | None = None) -> Database:
    """Load the rig DBC with ``strict=True``; any problem is one-line :class:`HilError`.

    ``path``: a DBC file, or a profile name of :data:`DBC_PROFILES`. The returned database remembers its
    file (:func:`dbc_path`) for later error messages.
    """
    path = resolve_dbc(path)
    dbc_path_ = Path(path) if path is not None else default_dbc_path()
    if dbc_path_.is_dir():
        raise HilError(f"DBC file {dbc_path_}: is a directory")
    if not dbc_path_.is_file():
        raise HilError(f"DBC file {dbc_path_}: not found")
    try:
        db = cantools.database.load_file(dbc_path_, database_format="dbc", strict=True)
    except (cantools.database.Error, ValueError, OSError, UnicodeDecodeError) as exc:
        detail = " ".join(str(exc).split()) or type(exc).__name__
        raise HilError(f"DBC file {dbc_path_}: {detail}") from exc
    if not isinstance(db, Database) or not db.messages:
        raise HilError(f"DBC file {dbc_path_}: defines no messages")
    setattr(db, DBC_PATH_ATTRIBUTE, dbc_path_)
    return db


def dbc_path(db: Database) -> Path | None:
    """The file ``db`` was loaded from by :func:`load_dbc` (``None`` for other databases)."""
    return getattr(db, DBC_PATH_ATTRIBUTE, None)


def dbc_label(db: Database) -> str:
    """``DBC file <path>`` (or just ``DBC``): the prefix of every error about ``db``."""
    path = dbc_path(db)
    return "DBC" if path is None else f"DBC file {path}"


def get_message(db: Database, message_name: str) -> Message:
    try:
        return db.get_message_by_name(message_name)
    except KeyError:
        raise HilError(f"{dbc_label(db)}: unknown CAN message {message_name!r}") from None


def cycle_time_s(db: Database, message_name: str) -> float:
    """Cycle time [s] from the message's ``GenMsgCycleTime`` [ms]."""
    message = get_message(db, message_name)
    if not message.cycle_time:
        raise HilError(f"{dbc_label(db)}: CAN message {message_name} has no GenMsgCycleTime "
                       "(event-driven)")
    return message.cycle_time / 1000.0
