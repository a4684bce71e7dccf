"""Where the committed tables and scenes live.

``tables/`` and ``scenes/`` of the repository are installed as the data packages
``trihex.tables`` and ``trihex.scenes`` (see pyproject.toml), so an editable and a regular
install find them the same way. ``$TRIHEX_TABLES`` and ``$TRIHEX_SCENES`` point elsewhere.
"""
from __future__ import annotations

import os
from importlib.resources import files
from pathlib import Path

from trihex.errors import TrihexError


def _package_dir(package: str, env: str) -> Path:
    override = os.environ.get(env)
    if override:
        return Path(override)
    return Path(str(files(package)))


def tables_dir() -> Path:
    """Directory of the built tables ($TRIHEX_TABLES or the installed ``trihex.tables``)."""
    return _package_dir("trihex.tables", "TRIHEX_TABLES")


def scenes_dir() -> Path:
    """Directory of the comparison scenes ($TRIHEX_SCENES or the installed ``trihex.scenes``)."""
    return _package_dir("trihex.scenes", "TRIHEX_SCENES")


def table_names() -> list[str]:
    """Names of the tables in :func:`tables_dir` (file stems)."""
    return sorted(p.stem for p in tables_dir().glob("*.npz"))


def resolve_table(name_or_path: str | os.PathLike) -> Path:
    """A table name ('blue', 'blue.npz') in :func:`tables_dir`, or a path to a .npz file.

    A value with a directory part, or naming an existing file, is a path; any other value is
    a name in the tables directory, with or without the ``.npz`` suffix. The path is not
    checked for existence (writers use this too); a directory is refused.
    """
    p = Path(name_or_path)
    if p.parent != Path(".") or p.is_file():
        path = p
    else:
        path = tables_dir() / (p.name if p.suffix == ".npz" else f"{p.name}.npz")
    if path.is_dir():
        raise TrihexError(f"table {path} is a directory; give a table name "
                          f"({', '.join(table_names())}) or a .npz file")
    return path
