"""Table names and paths: 'blue', 'blue.npz', explicit paths, directories, missing names."""
import shutil
from pathlib import Path

import pytest

from trihex.errors import TrihexError
from trihex.resources import resolve_table, table_names, tables_dir
from trihex.runtime.lut import load_lut
from trihex.runtime.tiling import load_tiling
from trihex.tablefile import TableError


def test01_a_name_with_or_without_suffix_is_the_installed_table(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)                          # no blue.npz here
    assert resolve_table("blue") == resolve_table("blue.npz") == tables_dir() / "blue.npz"
    assert resolve_table("blue").is_file()
    assert {"blue", "blue-type", "tiling"} <= set(table_names())


def test02_a_file_in_the_working_directory_or_a_path_is_a_path(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    shutil.copy(resolve_table("blue-type"), tmp_path / "blue.npz")
    assert resolve_table("blue.npz") == Path("blue.npz")
    assert load_lut("blue.npz").offsets.shape == (407, 37, 36)     # the local copy
    explicit = tmp_path / "sub" / "new.npz"                       # need not exist (writers)
    assert resolve_table(explicit) == explicit
    assert resolve_table(str(explicit)) == explicit


def test03_a_directory_is_refused(tmp_path):
    (tmp_path / "d.npz").mkdir()
    for value in (tmp_path, tmp_path / "d.npz"):
        with pytest.raises(TrihexError, match="is a directory; give a table name"):
            resolve_table(value)
    with pytest.raises(TrihexError, match="is a directory"):
        load_lut(tmp_path)


@pytest.mark.parametrize("loader", [load_lut, load_tiling], ids=["lut", "tiling"])
def test04_a_missing_name_lists_the_available_tables(loader):
    with pytest.raises(TableError) as info:
        loader("nosuch")
    msg = str(info.value)
    assert "table 'nosuch' not found" in msg and "\n" not in msg
    assert "available tables: " + ", ".join(table_names()) in msg


def test05_a_missing_path_names_the_file_and_the_fix(tmp_path):
    with pytest.raises(TableError) as info:
        load_lut(tmp_path / "none.npz")
    msg = str(info.value)
    assert f"{tmp_path / 'none.npz'} not found" in msg and "trihex build" in msg
    assert "available tables" not in msg


def test06_the_tables_directory_can_be_overridden(tmp_path, monkeypatch):
    shutil.copy(resolve_table("tiling"), tmp_path / "mine.npz")
    monkeypatch.setenv("TRIHEX_TABLES", str(tmp_path))
    assert table_names() == ["mine"]
    assert load_tiling("mine").irregular.n_types == 407
    with pytest.raises(TableError, match=r"available tables: mine \(or give"):
        load_tiling("tiling")
