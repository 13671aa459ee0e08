"""A test run writes nothing under the user's home: every cache lies in a temporary folder (conftest.py)."""

from __future__ import annotations

import os
import tempfile
from pathlib import Path


def _inside_tmp(path: str | Path) -> bool:
    return Path(path).resolve().is_relative_to(Path(tempfile.gettempdir()).resolve())


def test_every_cache_of_the_run_is_in_a_temporary_folder() -> None:
    import matplotlib

    home = Path.home().resolve()
    for var in ("DYNFM_HOME", "XDG_CACHE_HOME", "MPLCONFIGDIR", "HF_HOME"):
        value = os.environ.get(var)
        assert value and _inside_tmp(value) and not Path(value).resolve().is_relative_to(home / ".cache"), (var, value)
    assert _inside_tmp(matplotlib.get_cachedir()), matplotlib.get_cachedir()
    from dynfm.data import cache

    assert _inside_tmp(cache.home())
