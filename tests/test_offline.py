"""Nothing the project runs phones home: the variables that keep onnxruntime and Ray off the network are
set by importing the package, before either is imported (checked in a fresh interpreter)."""

import json
import os
import subprocess
import sys


def _env_after_import(env: dict[str, str]) -> dict[str, str]:
    code = ("import json, os, sys; import nnwarmstart; "
            "print(json.dumps({k: os.environ.get(k) for k in ('ORT_DISABLE_TELEMETRY', 'RAY_USAGE_STATS_ENABLED')}"
            " | {'ort_loaded': 'onnxruntime' in sys.modules}))")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120, check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


def test_import_sets_the_offline_switches_before_onnxruntime():
    env = {k: v for k, v in os.environ.items() if k not in ("ORT_DISABLE_TELEMETRY", "RAY_USAGE_STATS_ENABLED")}
    got = _env_after_import(env)
    assert got["ORT_DISABLE_TELEMETRY"] == "1"
    assert got["RAY_USAGE_STATS_ENABLED"] == "0"
    assert got["ort_loaded"] is False  # the switch is in place before anything can import onnxruntime


def test_a_callers_setting_wins():
    env = dict(os.environ, ORT_DISABLE_TELEMETRY="0", RAY_USAGE_STATS_ENABLED="1")
    got = _env_after_import(env)
    assert got["ORT_DISABLE_TELEMETRY"] == "0" and got["RAY_USAGE_STATS_ENABLED"] == "1"
