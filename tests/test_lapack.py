"""LAPACK without `scipy.linalg`'s package (`espijax._lapack`): a kernel with an eigenvalue call,
exported (cold), loaded from its artefact (warm) or without a cache folder (plain), runs in a
fresh process that never imports `scipy.linalg`, gives LAPACK's numbers, and a later
``import scipy.linalg`` is whole. Each case is a fresh process: what the preload changes is a
process's first LAPACK call."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

# a companion matrix of (s + 1)(s + 2)(s + 5) = s³ + 8s² + 17s + 10: eigenvalues -1, -2, -5
_SCRIPT = """
import json, sys
import jax.numpy as jnp, numpy as np
import espijax as ej
if sys.argv[2] == "missing":  # a scipy without one of the two modules: nothing may be left behind
    import espijax._lapack as lapack
    lapack._NAMES = ("cython_blas", "no_such_module")
    before = set(sys.modules), list(sys.meta_path)
    lapack.load_scipy_lapack()
    assert (set(sys.modules), list(sys.meta_path)) == before
# plain: no cache folder (not even the test session's ESPIJAX_CACHE), the kernel is a plain jit
ej.set_kernel_cache_dir(None if sys.argv[2] == "plain" else sys.argv[1])
eig = ej.kernel(lambda a: jnp.sort_complex(jnp.linalg.eigvals(a)), name="tests.eig")
values = np.asarray(eig(np.array([[0.0, 0.0, -10.0], [1.0, 0.0, -17.0], [0.0, 1.0, -8.0]])))
package_imported = "scipy.linalg" in sys.modules
import scipy.linalg
print(json.dumps({
    "values": values.real.tolist(), "imag": np.abs(values.imag).max().tolist(),
    "package_imported": package_imported,
    "bound": all(getattr(scipy.linalg, n) is sys.modules["scipy.linalg." + n] for n in ("cython_blas", "cython_lapack")),
    "scipy_eig": sorted(scipy.linalg.eigvals(np.diag([3.0, 1.0])).real.tolist()),
}))
"""


#: four fresh Python processes (a cold one among them): ~13 s, in the slow set
pytestmark = pytest.mark.slow


def _run(folder, mode):
    proc = subprocess.run([sys.executable, "-c", _SCRIPT, str(folder), mode], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr[-2000:]
    return json.loads(proc.stdout)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    folder = tmp_path_factory.mktemp("lapack")
    cold = _run(folder, "preload")
    assert list((folder / "aot").glob("tests.eig-*.jaxexport")), "the cold run wrote no artefact"
    return {
        "cold": cold,
        "warm": _run(folder, "preload"),
        "plain": _run(tmp_path_factory.mktemp("l3"), "plain"),
        "missing": _run(tmp_path_factory.mktemp("l2"), "missing"),
    }


@pytest.mark.parametrize("case", ["cold", "warm", "plain", "missing"])
def test_a_kernel_with_eig_gives_lapacks_numbers_and_scipy_linalg_imports_whole(runs, case):
    r = runs[case]
    # LAPACK's balanced QR on a 3x3 companion matrix with well separated roots: a few ulps
    np.testing.assert_allclose(r["values"], [-5.0, -2.0, -1.0], rtol=1e-13)
    assert r["imag"] <= 1e-13
    assert r["bound"] and r["scipy_eig"] == [1.0, 3.0]


@pytest.mark.parametrize("case", ["cold", "warm", "plain"])
def test_the_first_lapack_call_does_not_import_the_scipy_linalg_package(runs, case):
    assert runs[case]["package_imported"] is False


def test_without_the_modules_jaxlib_imports_scipy_linalg_itself(runs):
    assert runs["missing"]["package_imported"] is True
