"""The kernel pins of harness/kernels.py: where they are set, and that the user's word wins."""

import json
import os
import subprocess
import sys

from harness.kernels import OPT_OUT, PINS, cpu_flags, cpuinfo_field, pin_kernels

V3 = frozenset({"sse4_2", "avx", "avx2", "fma", "bmi2", "avx512f"})


def test_pins_set_on_an_avx2_x86_machine_and_the_users_own_value_kept():
    env = {"ATEN_CPU_CAPABILITY": "default"}
    done = pin_kernels(env, machine="x86_64", flags=V3, numpy_version="2.4.6")
    assert env["ATEN_CPU_CAPABILITY"] == "default" and "ATEN_CPU_CAPABILITY" not in done
    assert done == {k: v for k, v in PINS.items() if k != "ATEN_CPU_CAPABILITY"}
    assert env["NPY_DISABLE_CPU_FEATURES"].split()[0] == "X86_V4"
    old_numpy = pin_kernels(env := {}, machine="x86_64", flags=V3, numpy_version="1.26.4")
    assert "NPY_DISABLE_CPU_FEATURES" not in env and old_numpy["ATEN_CPU_CAPABILITY"] == "avx2"


def test_nothing_pinned_off_x86_without_avx2_or_when_opted_out():
    assert pin_kernels(env := {}, machine="aarch64", flags=V3) == {} and env == {}
    assert pin_kernels(env := {}, machine="x86_64", flags=frozenset({"sse4_2", "avx"})) == {}
    assert env == {}
    assert pin_kernels(env := {OPT_OUT: "1"}, machine="x86_64", flags=V3) == {}
    assert env == {OPT_OUT: "1"}


def test_cpu_flags_read_from_cpuinfo_text():
    text = "processor\t: 0\nmodel name\t: X\nflags\t\t: fpu avx2 fma\n\nprocessor\t: 1\nflags\t: fpu\n"
    assert cpu_flags(text) == frozenset({"fpu", "avx2", "fma"})
    assert cpu_flags("processor : 0\n") == frozenset()
    assert cpuinfo_field("model name", text) == "X" and cpuinfo_field("model name", "flags : a\n") is None


def test_importing_harness_pins_numpy_before_it_loads_and_provenance_says_so():
    # a fresh interpreter: numpy reads NPY_DISABLE_CPU_FEATURES once, when it loads
    code = (
        "import harness, numpy, json; from harness.provenance import numerics; print(json.dumps(numerics()))"
    )
    env = {k: v for k, v in os.environ.items() if k not in PINS and k != OPT_OUT}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True, check=True)
    rec = json.loads(out.stdout)
    if pin_kernels({}, flags=cpu_flags()):  # this machine gets the pins
        assert "X86_V4" not in rec["numpy_simd"].split()
        assert "NPY_DISABLE_CPU_FEATURES=X86_V4" in rec["kernel_pins"]
    else:
        assert rec["kernel_pins"] == "none"
