"""The VM's rates, all from one factor: ``K`` = the host's control rate over the VM's.

Under qemu's software emulation Python runs 15-20x slower, so ``.ci/vcan-vm.toml`` runs the
loop at 10 Hz instead of 100 Hz (``K = 10``) and multiplies every time that counts in control
ticks by ``K`` (``tests/hil/test_vm.py`` checks it). The bench follows the same factor: its grid
(200 Hz on the host) and its emulated drives' timer resolution (1 ms). What does not scale: the
sensors' rates and staleness bounds (Table V), which the bench keeps whatever the CPU.
"""

from __future__ import annotations

from pathlib import Path

from rovd.hil.config import CanConfig

from rovd.config import load_config, read_toml

ROOT = Path(__file__).resolve().parents[3]
VM_OVERLAY = ROOT / ".ci" / "vcan-vm.toml"
HOST = load_config(ROOT / "config" / "jhurov.toml")
VM = load_config(ROOT / "config" / "jhurov.toml", [VM_OVERLAY])
K = HOST.control.rate_hz / VM.control.rate_hz
HIL = read_toml(ROOT / "config" / "hil.toml")
BENCH_RATE_HZ = HIL["rate_hz"] / K  # 200 Hz / K = 20 Hz: the fastest sensor's rate
DRIVE_TICK_S = CanConfig().tick_s * K  # 1 ms x K = 10 ms: 2 % of a 500 ms drive period


def backend_kwargs() -> dict[str, float]:
    """What the daemon gives its CiA 402 backend from the VM's config (rovd.runtime.daemon)."""
    can = VM.thrusters.can
    return {
        "status_period": can.status_period,
        "enable_timeout": can.enable_timeout,
        "stall_tolerance": VM.daemon.overrun_limit_s,
    }
