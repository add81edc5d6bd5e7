import json
import subprocess
import sys

BOTTOM = {
    "estimator",
    "estimator.errors",
    "estimator.geometry",
    "estimator.io",
    "estimator.resources",
}


def test_the_objects_package_stands_on_the_bottom_layer_only():
    program = (
        "import json, sys, estimator.objects; "
        "print(json.dumps(sorted(m for m in sys.modules if m.startswith(('estimator', "
        "'teleop')))))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", program], capture_output=True, text=True, timeout=120
    )
    assert proc.returncode == 0, proc.stderr
    modules = set(json.loads(proc.stdout))
    assert {m for m in modules if not m.startswith("estimator.objects")} <= BOTTOM, modules
