"""PyTorch's CPU code path is pinned for every ``mre-bench`` process and its sandboxes, so a
training run's bits do not depend on whether the CPU has AVX-512 (``benchmark.numerics``); MKL's
only on Intel: on AMD its AVX2 mode would replace the path MKL takes there."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

from benchmark import numerics
from benchmark.cli.app import main
from benchmark.harness.sandbox import Limits, bwrap_command
from benchmark.numerics import (
    INTEL_ONLY,
    NATIVE,
    PINNED,
    cpu_environment,
    cpu_model,
    cpu_vendor,
    pin_cpu_numerics,
    pinned_for,
)

HAS_AVX2 = "avx2" in Path("/proc/cpuinfo").read_text() if Path("/proc/cpuinfo").is_file() else False


@pytest.fixture
def clean_environment(monkeypatch: pytest.MonkeyPatch) -> pytest.MonkeyPatch:
    """None of the pinning variables set; whatever the test sets is undone after it."""
    for name in (*PINNED, *INTEL_ONLY, NATIVE):
        monkeypatch.setenv(name, "x")  # so that teardown restores the original state
        monkeypatch.delenv(name)
    return monkeypatch


def test_the_command_line_pins_what_the_user_left_unset(
    clean_environment: pytest.MonkeyPatch,
) -> None:
    clean_environment.setenv("ONEDNN_MAX_CPU_ISA", "SSE41")  # a user's own choice is kept
    clean_environment.setattr(sys, "argv", ["mre-bench", "--help"])
    with pytest.raises(SystemExit) as exit_:
        main()
    assert exit_.value.code == 0
    assert cpu_environment() == {**pinned_for(cpu_vendor()), "ONEDNN_MAX_CPU_ISA": "SSE41"}


@pytest.mark.parametrize(
    ("vendor", "mkl"), [("GenuineIntel", "AVX2"), ("AuthenticAMD", None), ("", None)]
)
def test_mkl_is_pinned_on_intel_only(
    clean_environment: pytest.MonkeyPatch, vendor: str, mkl: str | None
) -> None:
    clean_environment.setattr(numerics, "cpu_vendor", lambda: vendor)
    assert pin_cpu_numerics().get("MKL_CBWR") == mkl
    assert os.environ.get("MKL_CBWR") == mkl
    assert pin_cpu_numerics()["ATEN_CPU_CAPABILITY"] == "avx2"


def test_a_user_can_pin_mkl_on_amd_too(clean_environment: pytest.MonkeyPatch) -> None:
    clean_environment.setattr(numerics, "cpu_vendor", lambda: "AuthenticAMD")
    clean_environment.setenv("MKL_CBWR", "AVX2")  # how a run made that way is reproduced
    assert pin_cpu_numerics() == {**PINNED, "MKL_CBWR": "AVX2"}


def test_the_cpu_is_named_from_cpuinfo(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    info = tmp_path / "cpuinfo"
    info.write_text(
        "processor\t: 0\nvendor_id\t: AuthenticAMD\ncpu family\t: 25\nmodel\t\t: 1\n"
        "model name\t: AMD EPYC 7B13\n\nprocessor\t: 1\nvendor_id\t: GenuineIntel\n"
    )
    real = Path

    def fake(*parts: str) -> Path:
        return info if parts == ("/proc/cpuinfo",) else real(*parts)

    monkeypatch.setattr(numerics, "Path", fake)
    assert cpu_vendor() == "AuthenticAMD"  # the first processor's, not the last
    assert cpu_model() == "AMD EPYC 7B13 (family 25, model 1)"


def test_native_turns_the_pinning_off(clean_environment: pytest.MonkeyPatch) -> None:
    clean_environment.setenv(NATIVE, "native")
    assert pin_cpu_numerics() == {}
    clean_environment.setenv(NATIVE, "pinned")  # anything else pins
    assert pin_cpu_numerics() == pinned_for(cpu_vendor())


def test_the_sandbox_gets_the_pinned_path(
    clean_environment: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    for name, value in pinned_for("GenuineIntel").items():
        clean_environment.setenv(name, value)
    if shutil.which("bwrap") is None:
        pytest.skip("bubblewrap is not installed")
    command = bwrap_command(tmp_path, tmp_path, Limits(), ["python"])
    cleared = command.index("--clearenv")
    for name, value in pinned_for("GenuineIntel").items():
        at = [i for i in range(len(command) - 2) if command[i : i + 3] == ["--setenv", name, value]]
        assert at and at[0] > cleared, name


@pytest.mark.skipif(not HAS_AVX2, reason="this CPU has no AVX2")
def test_a_pinned_process_runs_torch_on_the_avx2_path() -> None:
    code = (
        "from benchmark.numerics import pin_cpu_numerics; pin_cpu_numerics(); import torch; "
        "print(torch.backends.cpu.get_cpu_capability())"
    )
    env = {k: v for k, v in os.environ.items() if k not in {**PINNED, **INTEL_ONLY}}
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True,
                         check=True)  # fmt: skip
    assert out.stdout.strip() == "AVX2"
