"""The core must never import qgis (it runs in plain Python, tests/core use -p no:pytest_qgis)."""

import subprocess
import sys


def test_import_egsm_core_does_not_import_qgis():
    code = (
        "import sys, egsm.core; "
        "roots = {m.split('.')[0] for m in sys.modules}; "
        "bad = sorted(roots & {'qgis', 'PyQt5', 'processing'}); "
        "assert not bad, bad"
    )
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr


def test_plugin_package_import_is_lazy():
    """`import egsm` (the plugin __init__) must not import qgis either: classFactory is lazy."""
    code = "import sys, egsm; assert 'qgis' not in sys.modules; assert callable(egsm.classFactory)"
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
