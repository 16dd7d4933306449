"""The VM runner's parts that need no VM (``.ci/vm.py``): cpio writer, module order, vcan
description, job."""

from __future__ import annotations

import importlib.util
import io
import struct
import sys
from pathlib import Path

import pytest

# A CI tool beside the package, not in it (nothing of it belongs in the wheel): loaded by path.
_SPEC = importlib.util.spec_from_file_location(
    "ci_vm", Path(__file__).resolve().parents[2] / ".ci" / "vm.py"
)
assert _SPEC is not None and _SPEC.loader is not None
vm = importlib.util.module_from_spec(_SPEC)
sys.modules["ci_vm"] = vm  # dataclasses look their module up by name
_SPEC.loader.exec_module(vm)


def fake_module(info: dict[str, str]) -> bytes:
    """A minimal little-endian ELF64 object whose only named section is ``.modinfo``."""
    modinfo = b"".join(f"{k}={v}".encode() + b"\0" for k, v in info.items())
    shstrtab = b"\0.modinfo\0.shstrtab\0"
    body_off = 64
    modinfo_off, shstr_off = body_off, body_off + len(modinfo)
    shoff = shstr_off + len(shstrtab)
    head = bytearray(64)
    head[:6] = b"\x7fELF\x02\x01"
    struct.pack_into("<Q", head, 0x28, shoff)
    struct.pack_into("<HHH", head, 0x3A, 64, 3, 2)
    null = bytes(64)
    sec_modinfo = struct.pack("<IIQQQQ", 1, 1, 0, 0, modinfo_off, len(modinfo)).ljust(64, b"\0")
    sec_shstr = struct.pack("<IIQQQQ", 10, 3, 0, 0, shstr_off, len(shstrtab)).ljust(64, b"\0")
    return bytes(head) + modinfo + shstrtab + null + sec_modinfo + sec_shstr


def test_modinfo_is_read_from_the_elf_section():
    ko = fake_module({"license": "GPL", "depends": "can,can-dev", "name": "vcan"})
    assert vm.elf_modinfo(ko) == {"license": "GPL", "depends": "can,can-dev", "name": "vcan"}
    with pytest.raises(ValueError, match="ELF64"):
        vm.elf_modinfo(b"\x7fELF\x01\x01" + bytes(64))


def test_load_order_puts_every_dependency_first_once():
    mods = {
        "can": fake_module({"depends": ""}),
        "can_dev": fake_module({"depends": ""}),
        "can_raw": fake_module({"depends": "can"}),
        "vcan": fake_module({"depends": "can-dev"}),  # names in modinfo use '-'
        "9p": fake_module({"depends": "9pnet,netfs"}),
        "9pnet": fake_module({"depends": ""}),
        "netfs": fake_module({"depends": "fscache"}),
        "fscache": fake_module({"depends": ""}),
    }
    order = vm.load_order(mods, ("9p", "can_raw", "vcan"))
    assert sorted(order) == sorted(mods)  # each once, nothing unasked for
    for name, ko in mods.items():
        for dep in filter(None, vm.elf_modinfo(ko)["depends"].split(",")):
            assert order.index(dep.replace("-", "_")) < order.index(name)
    with pytest.raises(KeyError, match=r"fscache not in the kernel package \(netfs <- 9p\)"):
        vm.load_order({k: v for k, v in mods.items() if k != "fscache"}, ("9p",))


def parse_newc(data: bytes) -> list[tuple[str, int, bytes]]:
    """Read back a newc archive (the format the kernel unpacks)."""
    out, pos = [], 0
    while True:
        assert data[pos : pos + 6] == b"070701"
        f = [int(data[pos + 6 + 8 * i : pos + 14 + 8 * i], 16) for i in range(13)]
        mode, size, namesize = f[1], f[6], f[11]
        name_at = pos + 110
        name = data[name_at : name_at + namesize - 1].decode()
        body = name_at + namesize + (-(110 + namesize) % 4)
        if name == "TRAILER!!!":
            return out
        out.append((name, mode, data[body : body + size]))
        pos = body + size + (-size % 4)


def test_newc_archive_round_trips_with_4_byte_alignment():
    entries = [("bin", 0o040755, b""), ("bin/sh", 0o120777, b"busybox"), ("init", 0o100755, b"x")]
    buf = io.BytesIO()
    vm.write_newc(entries, buf)
    assert len(buf.getvalue()) % 4 == 0
    assert parse_newc(buf.getvalue()) == entries


def test_vcan_is_brought_up_as_the_systemd_files_describe_it(tmp_path: Path):
    link = vm.vcan_link()
    assert link == vm.VcanLink("vcan0", "vcan", 1000)
    (tmp_path / "vcan0.netdev").write_text("[NetDev]\nName=can9\nKind=bond\n")
    (tmp_path / "vcan0.link").write_text("[Link]\nTransmitQueueLength=10\n")
    with pytest.raises(ValueError, match="Kind=bond"):
        vm.vcan_link(tmp_path)


def test_job_script_quotes_the_command_and_sets_the_queue_length():
    job = vm._job_script(
        ["python", "-c", "print('a b')"],
        Path("/w d"),
        {"A": "x y"},
        vm.VcanLink("vcan0", "vcan", 7),
    )
    lines = job.splitlines()
    assert "ip link add dev vcan0 type vcan" in lines
    assert "ip link set dev vcan0 txqueuelen 7 up" in lines
    assert "export A='x y'" in lines
    assert "cd '/w d'" in lines
    assert lines[-1] == "exec python -c 'print('\"'\"'a b'\"'\"')'"


def test_qemu_runs_without_network_or_kvm(tmp_path: Path):
    img = vm.Image(tmp_path / "k", tmp_path / "i")
    argv = vm.qemu_command("qemu", img, tmp_path, tmp_path / "c", tmp_path / "o", 2, 512)
    assert argv[argv.index("-nic") + 1] == "none"
    assert argv[argv.index("-accel") + 1].startswith("tcg")
    assert argv[argv.index("-cpu") + 1] == "max"
    shares = [argv[i + 1] for i, a in enumerate(argv) if a == "-virtfs"]
    assert "readonly=on" in shares[0] and "path=/," in shares[0]
    assert f"path={tmp_path}," in shares[1] and "readonly" not in shares[1]


def test_vm_config_scales_every_tick_counted_time_by_one_factor():
    from tests.e2e.vcan import rates

    host, vm_cfg, k = rates.HOST, rates.VM, rates.K
    assert k == 10.0
    # Each supervision keeps the number of control ticks of slack it has on the vehicle.
    for name in (
        "heartbeat_period",
        "master_heartbeat_period",
        "command_timeout",
        "status_period",
        "enable_timeout",
        "startup_timeout",
    ):
        want = getattr(host.thrusters.can, name) * k
        assert getattr(vm_cfg.thrusters.can, name) == pytest.approx(want), name
    assert vm_cfg.daemon.overrun_limit_s == pytest.approx(host.daemon.overrun_limit_s * k)
    # What the bench sends stays at Table V rates, and the daemon's staleness bounds with it.
    assert vm_cfg.sensors.stale_after() == host.sensors.stale_after()
    assert rates.BENCH_RATE_HZ == 20.0
    assert pytest.approx(0.01) == rates.DRIVE_TICK_S
    assert vm_cfg.thrusters.can.interface == "socketcan"
    assert vm_cfg.thrusters.can.channel == vm.vcan_link().name
