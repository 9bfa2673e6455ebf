"""The DEM kernels' numba cache is keyed by all kernel sources together."""
import shutil

import voxperm.dem  # noqa: F401  (registers the locator)
from voxperm.dem import _cache, _contact, _forces


def test_locator_is_first_and_serves_only_dem_kernels():
    assert _cache._IMPL._locator_classes[0] is _cache.KernelHashLocator
    f = _forces.pair_forces.py_func
    loc = _cache.KernelHashLocator.from_function(f, f.__code__.co_filename)
    assert loc is not None and loc.get_source_stamp() == _cache.sources_digest(_cache.kernel_sources())
    # a module outside voxperm/dem is left to numba's own locators
    from voxperm.stokes import _kernels
    g = _kernels.norm2.py_func
    assert _cache.KernelHashLocator.from_function(g, g.__code__.co_filename) is None


def test_stamp_changes_when_an_inlined_sibling_changes(tmp_path):
    """Editing the contact law (inlined into the force loop) changes the stamp
    that the force loop's cache entry is checked against."""
    for p in _cache.kernel_sources():
        shutil.copy(p, tmp_path / p.name)
    before = _cache.sources_digest(_cache.kernel_sources(tmp_path))
    contact = tmp_path / "_contact.py"
    contact.write_text(contact.read_text() + "\n# a changed contact law\n")
    after = _cache.sources_digest(_cache.kernel_sources(tmp_path))
    assert before != after
    assert {p.name for p in _cache.kernel_sources(tmp_path)} >= {"_contact.py", "_forces.py",
                                                                 "_stepper.py", "_motion.py"}


def test_import_writes_no_stamp_file():
    """The old import-time refresh wrote a stamp into __pycache__; nothing does now."""
    stamp = _cache.HERE / "__pycache__" / "voxperm_dem_kernels.sha1"
    assert not stamp.exists()
    assert _contact.series(2.0, 2.0) == 1.0
