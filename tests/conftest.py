"""Suite-wide settings."""
import os

# The suite checks results, not speed: every function runs in CasADi's virtual machine, so that a cold
# cache never adds minutes of compiling the robot. tests/test_compiled.py sets its own policy and cache
# and checks the compiled functions against the VM. Export TRIPEDAL_COMPILE=auto to run the suite compiled.
os.environ.setdefault("TRIPEDAL_COMPILE", "0")


import pytest  # noqa: E402


@pytest.fixture
def cache(tmp_path, monkeypatch):
    """A private cache directory (compiled libraries and built functions), the default compile
    policy and the function cache on: for the tests of stability.compiled and function_cache."""
    from stability import compiled, function_cache
    monkeypatch.setenv(compiled.CACHE_ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(compiled.COMPILE_ENV, raising=False)
    monkeypatch.delenv(function_cache.FUNCTION_CACHE_ENV, raising=False)
    return tmp_path / "cache"
