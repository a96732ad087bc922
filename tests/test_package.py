import subprocess
import sys


def test_every_public_name_resolves():
    import hjcp

    missing = [name for name in hjcp.__all__ if getattr(hjcp, name, None) is None]
    assert missing == []


def test_import_hjcp_stays_free_of_torch():
    code = "import sys, hjcp; print('torch' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "False"
