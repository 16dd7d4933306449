"""Run a command next to a real SocketCAN ``vcan0``: Debian's kernel in a small qemu VM.

This machine's kernel has no CAN, so the daemon and the bench otherwise meet only over
python-can's ``udp_multicast``. Here Debian's own kernel package (which carries ``can``,
``can-raw`` and ``vcan`` as modules) boots under qemu with a busybox initramfs built from the
package's files; the host's root is shared read-only over 9p and ``chroot`` gives the guest the
host's Python and the project's ``.venv`` at the same paths; a work folder is shared read-write
at its own path. The guest brings up ``vcan0`` as ``systemd/vcan0.netdev`` and
``systemd/vcan0.link`` describe it, runs one command and powers off.

- No network: ``-nic none``; the guest has ``lo`` and ``vcan0`` only.
- Only software emulation works on this machine's hosts (a KVM guest hangs in the firmware),
  with ``-cpu max`` (numpy needs the host's instruction set); Python runs ~15-20x slower.
- Bounded: the VM is killed after ``timeout`` seconds; temporary files go with it.

``python .ci/vm.py [--install] [--timeout S] [--work DIR] -- CMD...`` prints the command's
output and exits with its exit code (124 on timeout, 3 when no VM can be made here).
"""

from __future__ import annotations

import configparser
import contextlib
import gzip
import hashlib
import io
import os
import resource
import shlex
import shutil
import signal
import struct
import subprocess
import sys
import tarfile
import tempfile
import time
from dataclasses import dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
CACHE = Path(os.environ.get("ROVD_VM_CACHE", "~/.cache/rovd-vm")).expanduser()
QEMU = "qemu-system-x86_64"
KERNEL_META = "linux-image-amd64"
BUSYBOX_PKG = "busybox-static"
# What the guest needs from the kernel package; dependencies are added from each module's
# own modinfo (the package has no modules.dep: depmod runs only when it is installed).
# sch_tbf: a slow queue (a full transmit queue); sch_ingress (clsact), cls_basic, em_canid,
# act_gact: dropping one node's frames by CAN id (a node falls silent).
WANTED_MODULES = (
    "virtio_pci",
    "9pnet_virtio",
    "9p",
    "can_raw",
    "vcan",
    "sch_tbf",
    "sch_ingress",
    "cls_basic",
    "em_canid",
    "act_gact",
)
# Only these folders of the package are unpacked: a whole kernel's modules are ~400 MB.
MODULE_DIRS = (
    "kernel/drivers/virtio/",
    "kernel/net/9p/",
    "kernel/fs/9p/",
    "kernel/fs/netfs/",
    "kernel/fs/fscache/",
    "kernel/net/can/",
    "kernel/drivers/net/can/",
    "kernel/net/sched/",
)
EXIT_TIMEOUT = 124
EXIT_UNAVAILABLE = 3
_MARK = "rovd-vm: exit "


class VmUnavailable(RuntimeError):
    """No VM can be made here; the message says what is missing and how to get it."""


@dataclass
class VmResult:
    """One command's run in the VM: its exit code (None on timeout), its output (stdout and
    stderr interleaved) and the guest's console (kernel and init messages)."""

    rc: int | None
    output: str
    console: str
    wall_s: float
    timed_out: bool = False
    cpu_s: float = float("nan")  # host CPU time qemu used (all its threads)
    load: tuple[float, float] = (float("nan"), float("nan"))  # host 1-min load, start and end
    nice: int = 0

    def summary(self) -> str:
        """Wall time, and how much of the host the VM got: an emulated CPU that is starved by
        other work on the host shows it here, not inside the guest."""
        return (
            f"{self.wall_s:.1f} s; qemu used {self.cpu_s:.0f} CPU-s "
            f"({self.cpu_s / self.wall_s:.2f} of {os.cpu_count()} host cores at nice "
            f"{self.nice}), host load {self.load[0]:.1f} -> {self.load[1]:.1f}"
        )


@dataclass(frozen=True)
class VcanLink:
    """The bench's virtual CAN interface as the project's systemd files describe it."""

    name: str = "vcan0"
    kind: str = "vcan"
    txqueuelen: int = 1000


def _systemd_ini(path: Path) -> configparser.ConfigParser:
    p = configparser.ConfigParser(interpolation=None, strict=False, comment_prefixes=("#", ";"))
    p.optionxform = str  # systemd keys are case sensitive
    p.read_string(path.read_text())
    return p


def vcan_link(systemd_dir: Path = ROOT / "systemd") -> VcanLink:
    """Name and kind from ``vcan0.netdev``, transmit queue length from ``vcan0.link``.

    Raises:
        ValueError: the files do not describe a vcan device.
    """
    netdev = _systemd_ini(systemd_dir / "vcan0.netdev")
    name, kind = netdev.get("NetDev", "Name"), netdev.get("NetDev", "Kind")
    if kind != "vcan":
        raise ValueError(f"{systemd_dir / 'vcan0.netdev'}: Kind={kind}, expected vcan")
    link = _systemd_ini(systemd_dir / "vcan0.link")
    qlen = int(link.get("Link", "TransmitQueueLength"))
    return VcanLink(name=name, kind=kind, txqueuelen=qlen)


# -- the initramfs ------------------------------------------------------------------------


def write_newc(entries: list[tuple[str, int, bytes]], out: io.BufferedIOBase) -> None:
    """A cpio archive in the kernel's ``newc`` format: ``(path, mode, data)`` per entry.

    For a symlink, ``data`` is its target. Directories must come before what they hold.
    """

    def pad(n: int) -> bytes:
        return b"\0" * (-n % 4)

    for ino, (path, mode, data) in enumerate([*entries, ("TRAILER!!!", 0, b"")], start=1):
        name = path.encode() + b"\0"
        fields = (ino, mode, 0, 0, 1, 0, len(data), 0, 0, 0, 0, len(name), 0)
        head = b"070701" + b"".join(b"%08X" % f for f in fields)
        out.write(head + name + pad(len(head) + len(name)) + data + pad(len(data)))


def elf_modinfo(ko: bytes) -> dict[str, str]:
    """The ``.modinfo`` section of a kernel module (ELF64, little endian) as a dict."""
    if ko[:4] != b"\x7fELF" or ko[4] != 2 or ko[5] != 1:
        raise ValueError("not a little-endian ELF64 kernel module")
    (shoff,) = struct.unpack_from("<Q", ko, 0x28)
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", ko, 0x3A)
    sections = [struct.unpack_from("<IIQQQQ", ko, shoff + i * shentsize) for i in range(shnum)]
    strtab = sections[shstrndx]
    for sh_name, _type, _flags, _addr, offset, size in sections:
        start = strtab[4] + sh_name
        if ko[start : ko.index(b"\0", start)] == b".modinfo":
            info = {}
            for item in ko[offset : offset + size].split(b"\0"):
                key, sep, value = item.decode(errors="replace").partition("=")
                if sep:
                    info[key] = value
            return info
    return {}


def _modname(path: str) -> str:
    return Path(path).name.removesuffix(".ko").replace("-", "_")


def load_order(modules: dict[str, bytes], wanted: tuple[str, ...]) -> list[str]:
    """Module names (``-`` as ``_``) in an order that loads each after its dependencies.

    ``modules`` maps a module's name to its ``.ko`` bytes.

    Raises:
        KeyError: a wanted module or a dependency is not among ``modules``.
    """
    order: list[str] = []

    def visit(name: str, chain: tuple[str, ...]) -> None:
        if name in order:
            return
        if name not in modules:
            via = " <- ".join(chain) if chain else "wanted"
            raise KeyError(f"kernel module {name} not in the kernel package ({via})")
        deps = elf_modinfo(modules[name]).get("depends", "")
        for dep in filter(None, deps.split(",")):
            visit(dep.replace("-", "_"), (name, *chain))
        order.append(name)

    for w in wanted:
        visit(w, ())
    return order


INIT = r"""#!/bin/busybox sh
# PID 1 of the rovd test VM: modules, the host's root, vcan, one command, power off.
/bin/busybox --install -s /bin
export PATH=/bin
mkdir -p /proc /sys /dev /host
mount -t proc proc /proc
mount -t sysfs sys /sys
mount -t devtmpfs dev /dev
for m in $(cat /modules.order); do insmod /modules/$m.ko || echo "rovd-vm: insmod $m failed"; done
arg() { tr ' ' '\n' </proc/cmdline | sed -n "s/^$1=//p"; }
WORK=$(arg rovd_work)
o=trans=virtio,version=9p2000.L,msize=512000
mount -t 9p -o $o,ro,cache=loose hostroot /host || echo "rovd-vm: no host root"
mount -t proc proc /host/proc
mount -t sysfs sys /host/sys
mount -t devtmpfs dev /host/dev
mkdir -p /host/dev/pts /host/dev/shm /keep
mount -t devpts -o ptmxmode=0666,mode=0620 devpts /host/dev/pts
mount -t tmpfs tmp /host/dev/shm
mount -t tmpfs run /host/run
# /tmp becomes the guest's own tmpfs; a project or work folder under the host's /tmp is bound
# back from the host's tree first.
mount -o bind /host/tmp /keep
mount -t tmpfs tmp /host/tmp
for p in $(arg rovd_cwd) "$WORK"; do
    case "$p" in /tmp/*) mkdir -p "/host$p" && mount -o bind "/keep${p#/tmp}" "/host$p";; esac
done
mount -t 9p -o $o,cache=mmap work "/host$WORK" || echo "rovd-vm: no work share"
rc=1
if [ -x /host/bin/sh ] && [ -f "/host$WORK/.rovd-vm/job.sh" ]; then
    chroot /host /bin/sh "$WORK/.rovd-vm/job.sh" </dev/null >/dev/ttyS1 2>&1
    rc=$?
else
    echo "rovd-vm: no shell or no job in the guest (host root or work share not mounted)"
fi
echo "rovd-vm: exit $rc"
sync
poweroff -f
"""


def _job_script(cmd: list[str], cwd: Path, env: dict[str, str], link: VcanLink) -> str:
    """The shell script the guest runs in the chroot: vcan up, then the command."""
    exports = "".join(f"export {k}={shlex.quote(v)}\n" for k, v in sorted(env.items()))
    n = shlex.quote(link.name)
    return (
        "set -e\n"
        "ip link set lo up\n"
        f"ip link add dev {n} type {link.kind}\n"
        f"ip link set dev {n} txqueuelen {link.txqueuelen} up\n"
        "set +e\n"
        f"{exports}"
        f"cd {shlex.quote(str(cwd))}\n"
        f"exec {shlex.join(cmd)}\n"
    )


# -- what the VM is made of ---------------------------------------------------------------


def _run(cmd: list[str], **kw) -> subprocess.CompletedProcess:
    return subprocess.run(cmd, capture_output=True, text=True, check=False, **kw)


def _apt_get(args: list[str], cwd: Path | None = None) -> None:
    if shutil.which("apt-get") is None:
        raise VmUnavailable("apt-get not found: install qemu-system-x86 and can-utils by hand")
    base = ["apt-get", "-q", "-o", "APT::Sandbox::User=root"]
    p = _run([*base, *args], cwd=cwd)
    if p.returncode != 0 and "update" not in args:
        # A fresh machine has no package lists yet: update once and retry.
        _run([*base, "update"])
        p = _run([*base, *args], cwd=cwd)
    if p.returncode != 0:
        raise VmUnavailable(f"`apt-get {' '.join(args)}` failed: {p.stderr.strip()[-800:]}")


def ensure_host_tools(install: bool) -> str:
    """Path of qemu; with ``install``, apt-get installs qemu and can-utils (candump) if missing.

    Raises:
        VmUnavailable: missing and not installable here.
    """
    missing = []
    if shutil.which(QEMU) is None:
        missing.append("qemu-system-x86")
    if shutil.which("candump") is None:
        missing.append("can-utils")
    if missing and install:
        if os.geteuid() != 0:
            raise VmUnavailable(f"need root to install {' '.join(missing)}")
        _apt_get(["install", "-y", "--no-install-recommends", *missing])
        missing = []
    if missing:
        raise VmUnavailable(
            f"missing {' '.join(missing)}: `apt-get install {' '.join(missing)}` "
            "(or `python .ci/vm.py --install`)"
        )
    path = shutil.which(QEMU)
    if path is None:
        raise VmUnavailable(f"{QEMU} not found after installing qemu-system-x86")
    return path


def _download(pkg: str, cache: Path, install: bool) -> Path:
    """The cached ``.deb`` of ``pkg`` (``apt-get download`` when ``install``)."""
    found = sorted(cache.glob(f"{pkg}_*.deb"))
    if found:
        return found[-1]
    if not install:
        raise VmUnavailable(f"{pkg} not in {cache}: run `python .ci/vm.py --install`")
    cache.mkdir(parents=True, exist_ok=True)
    _apt_get(["download", pkg], cwd=cache)
    found = sorted(cache.glob(f"{pkg}_*.deb"))
    if not found:
        raise VmUnavailable(f"`apt-get download {pkg}` left no .deb in {cache}")
    return found[-1]


def _kernel_package(cache: Path, install: bool) -> str:
    """The versioned package behind ``linux-image-amd64`` (e.g. linux-image-6.1.0-58-amd64)."""
    pinned = cache / "kernel-package"
    if pinned.exists():
        return pinned.read_text().strip()
    if not install:
        raise VmUnavailable(f"no kernel in {cache}: run `python .ci/vm.py --install`")
    p = _run(["apt-cache", "depends", KERNEL_META])
    if p.returncode != 0 or "Depends:" not in p.stdout:
        _apt_get(["update"])
        p = _run(["apt-cache", "depends", KERNEL_META])
    deps = [ln.split(":", 1)[1].strip() for ln in p.stdout.splitlines() if "Depends:" in ln]
    image = [d for d in deps if d.startswith("linux-image-")]
    if not image:
        raise VmUnavailable(f"`apt-cache depends {KERNEL_META}` names no kernel: {p.stdout!r}")
    cache.mkdir(parents=True, exist_ok=True)
    pinned.write_text(image[0] + "\n")
    return image[0]


def _deb_members(deb: Path, want) -> dict[str, bytes]:
    """Members of a ``.deb``'s data whose path (without ``./``) ``want`` accepts."""
    p = subprocess.Popen(["dpkg-deb", "--fsys-tarfile", str(deb)], stdout=subprocess.PIPE)
    out: dict[str, bytes] = {}
    assert p.stdout is not None
    with tarfile.open(fileobj=p.stdout, mode="r|") as tar:
        for m in tar:
            name = m.name.removeprefix("./")
            if m.isfile() and want(name):
                f = tar.extractfile(m)
                assert f is not None
                out[name] = f.read()
    if p.wait() != 0:
        raise VmUnavailable(f"dpkg-deb could not read {deb}")
    return out


@dataclass
class Image:
    """A bootable kernel and the initramfs built for it."""

    kernel: Path
    initramfs: Path
    modules: list[str] = field(default_factory=list)


def ensure_image(cache: Path = CACHE, install: bool = False) -> Image:
    """Kernel and initramfs in ``cache``, downloaded and built on first use.

    Raises:
        VmUnavailable: the packages cannot be had, or lack a module the guest needs.
    """
    if shutil.which("dpkg-deb") is None:
        raise VmUnavailable("dpkg-deb not found (a Debian host is needed for the kernel package)")
    pkg = _kernel_package(cache, install)
    key = hashlib.sha256((pkg + INIT + repr(WANTED_MODULES)).encode()).hexdigest()[:12]
    built = cache / f"build-{key}"
    kernel, initramfs = built / "vmlinuz", built / "initramfs.cpio.gz"
    order_file = built / "modules.order"
    if kernel.exists() and initramfs.exists() and order_file.exists():
        return Image(kernel, initramfs, order_file.read_text().split())
    kdeb = _download(pkg, cache, install)
    bdeb = _download(BUSYBOX_PKG, cache, install)
    files = _deb_members(
        kdeb,
        lambda n: (
            n.startswith("boot/vmlinuz-")
            or (n.startswith("lib/modules/") and n.endswith(".ko") and _in_module_dirs(n))
        ),
    )
    vmlinuz = [v for k, v in files.items() if k.startswith("boot/vmlinuz-")]
    if not vmlinuz:
        raise VmUnavailable(f"{kdeb.name} has no boot/vmlinuz-*")
    mods = {_modname(k): v for k, v in files.items() if k.endswith(".ko")}
    try:
        order = load_order(mods, WANTED_MODULES)
    except KeyError as e:
        raise VmUnavailable(str(e.args[0])) from None
    bb = _deb_members(bdeb, lambda n: n == "bin/busybox")
    if "bin/busybox" not in bb:
        raise VmUnavailable(f"{bdeb.name} has no bin/busybox")
    entries: list[tuple[str, int, bytes]] = [
        ("bin", 0o040755, b""),
        ("bin/busybox", 0o100755, bb["bin/busybox"]),
        ("init", 0o100755, INIT.encode()),
        ("modules", 0o040755, b""),
        ("modules.order", 0o100644, ("\n".join(order) + "\n").encode()),
        *[(f"modules/{m}.ko", 0o100644, mods[m]) for m in order],
    ]
    tmp = Path(tempfile.mkdtemp(dir=cache, prefix=".build-"))
    try:
        (tmp / "vmlinuz").write_bytes(vmlinuz[0])
        with gzip.open(tmp / "initramfs.cpio.gz", "wb", compresslevel=6) as f:
            write_newc(entries, f)
        (tmp / "modules.order").write_text("\n".join(order) + "\n")
        if built.exists():
            shutil.rmtree(built)
        tmp.rename(built)
    finally:
        shutil.rmtree(tmp, ignore_errors=True)
    return Image(kernel, initramfs, order)


def _in_module_dirs(name: str) -> bool:
    rel = name.split("/", 3)[-1]  # lib/modules/<version>/<rel>
    return rel.startswith(MODULE_DIRS)


# -- running ------------------------------------------------------------------------------


def qemu_command(
    qemu: str,
    image: Image,
    work: Path,
    consolelog: Path,
    outlog: Path,
    smp: int,
    memory_mb: int,
    cwd: Path = ROOT,
) -> list[str]:
    """The qemu command line: TCG, no network, host root read-only, ``work`` read-write.

    Raises:
        ValueError: a path with white space (the kernel command line carries them).
    """
    for p in (work, cwd):
        if any(c.isspace() for c in str(p)):
            raise ValueError(f"vm.py cannot share a path with white space: {p!r}")
    append = f"console=ttyS0 quiet loglevel=3 panic=-1 rovd_work={work} rovd_cwd={cwd}"
    return [
        qemu,
        "-accel",
        "tcg,thread=multi",
        "-cpu",
        "max",
        "-smp",
        str(smp),
        "-m",
        str(memory_mb),
        "-nodefaults",
        "-no-user-config",
        "-display",
        "none",
        "-nic",
        "none",
        "-no-reboot",
        "-kernel",
        str(image.kernel),
        "-initrd",
        str(image.initramfs),
        "-append",
        append,
        "-serial",
        f"file:{consolelog}",
        "-serial",
        f"file:{outlog}",
        "-virtfs",
        "local,path=/,mount_tag=hostroot,security_model=none,readonly=on,multidevs=remap",
        "-virtfs",
        f"local,path={work},mount_tag=work,security_model=none,multidevs=remap",
    ]


NICE = -10
"""qemu's niceness on the host. The guest's emulated hardware and daemon need about one host
core without pause (a guest stall longer than 0.2 s makes a 20 Hz sensor stale); on a shared
host the scheduler otherwise hands that core to other work in slices of 0.2-0.6 s (measured in
the bench's stall record). At -10 the fair scheduler weighs each vCPU thread like ~9 ordinary
tasks, so the VM gets the CPU it needs while other work still runs; never a real-time policy,
which would let two busy vCPU threads lock the host out."""

GUEST_ENV = {
    "PATH": "/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin",
    "HOME": "/tmp",
    "LANG": "C.UTF-8",
    "TERM": "dumb",  # the output is a serial line: no colour codes
    "PYTHONUNBUFFERED": "1",
    "PYTHONDONTWRITEBYTECODE": "1",  # the host's tree is read-only in the guest
    "ROVD_IN_VM": "1",
}


def run(
    cmd: list[str],
    work: Path,
    *,
    cwd: Path = ROOT,
    timeout: float = 600.0,
    env: dict[str, str] | None = None,
    install: bool = False,
    cache: Path = CACHE,
    smp: int = 2,
    memory_mb: int = 2048,
    nice: int = NICE,
    echo: io.TextIOBase | None = None,
) -> VmResult:
    """Run ``cmd`` in the VM with ``cwd`` as its folder and ``work`` shared read-write.

    Paths are the host's: the guest sees the host's tree read-only at the same paths, and
    ``work`` writable at its own. ``echo``: a stream that gets the output as it comes.
    ``nice``: qemu's (and so every vCPU thread's) niceness on the host, see :data:`NICE`.

    Raises:
        VmUnavailable: qemu or the kernel cannot be had here (the message says why).
    """
    if os.geteuid() != 0:
        raise VmUnavailable("the VM shares the host's root over 9p: run as root")
    qemu = ensure_host_tools(install)
    image = ensure_image(cache, install)
    link = vcan_link()
    work = work.resolve()
    work.mkdir(parents=True, exist_ok=True)
    job_dir = work / ".rovd-vm"
    job_dir.mkdir(exist_ok=True)
    (job_dir / "job.sh").write_text(
        _job_script(cmd, cwd.resolve(), {**GUEST_ENV, **(env or {})}, link)
    )
    t0 = time.monotonic()
    load0 = os.getloadavg()[0]
    cpu0 = _children_cpu()
    with tempfile.TemporaryDirectory(prefix="rovd-vm-") as tmp:
        consolelog, outlog = Path(tmp) / "console.log", Path(tmp) / "output.log"
        outlog.touch()
        argv = qemu_command(qemu, image, work, consolelog, outlog, smp, memory_mb, cwd.resolve())
        proc = subprocess.Popen(
            argv,
            stdin=subprocess.DEVNULL,
            stdout=subprocess.PIPE,
            stderr=subprocess.STDOUT,
            start_new_session=True,
            # Before exec: every thread qemu starts inherits it.
            preexec_fn=lambda: os.setpriority(os.PRIO_PROCESS, 0, nice),
        )
        timed_out = False
        shown = 0
        try:
            while proc.poll() is None:
                if time.monotonic() - t0 > timeout:
                    timed_out = True
                    break
                shown = _echo_new(outlog, shown, echo)
                time.sleep(0.2)
        finally:
            if proc.poll() is None:
                with contextlib.suppress(ProcessLookupError):
                    os.killpg(proc.pid, signal.SIGKILL)
            qemu_out = proc.communicate()[0].decode(errors="replace")
        _echo_new(outlog, shown, echo)
        output = outlog.read_text(errors="replace")
        console = consolelog.read_text(errors="replace") if consolelog.exists() else ""
    shutil.rmtree(job_dir, ignore_errors=True)
    console += qemu_out
    rc = None
    for line in console.splitlines():
        if line.startswith(_MARK):
            rc = int(line[len(_MARK) :].strip())
    return VmResult(
        rc,
        output,
        console,
        time.monotonic() - t0,
        timed_out,
        cpu_s=_children_cpu() - cpu0,
        load=(load0, os.getloadavg()[0]),
        nice=nice,
    )


def _children_cpu() -> float:
    ru = resource.getrusage(resource.RUSAGE_CHILDREN)
    return ru.ru_utime + ru.ru_stime


def _echo_new(path: Path, shown: int, echo: io.TextIOBase | None) -> int:
    if echo is None:
        return shown
    with open(path, "rb") as f:
        f.seek(shown)
        new = f.read()
    if new:
        echo.write(new.decode(errors="replace"))
        echo.flush()
    return shown + len(new)


def main(argv: list[str] | None = None) -> int:
    """``python .ci/vm.py [--install] [--timeout S] [--work DIR] -- CMD...``."""
    import argparse

    p = argparse.ArgumentParser(prog="python .ci/vm.py", description=__doc__.split("\n")[0])
    p.add_argument("--install", action="store_true", help="apt-get what is missing")
    p.add_argument("--timeout", type=float, default=600.0, help="kill the VM after [s]")
    p.add_argument("--work", type=Path, default=ROOT / "out" / "vm", help="read-write folder")
    p.add_argument("--cwd", type=Path, default=ROOT, help="the command's folder")
    p.add_argument("--smp", type=int, default=2)
    p.add_argument("--memory", type=int, default=2048, help="[MiB]")
    p.add_argument("--nice", type=int, default=NICE, help="qemu's niceness on the host")
    p.add_argument("--env", action="append", default=[], metavar="K=V", help="guest variable")
    p.add_argument("cmd", nargs="+")
    a = p.parse_args(argv)
    try:
        r = run(
            a.cmd,
            a.work,
            env=dict(kv.split("=", 1) for kv in a.env),
            cwd=a.cwd,
            timeout=a.timeout,
            install=a.install,
            smp=a.smp,
            memory_mb=a.memory,
            nice=a.nice,
            echo=sys.stdout,
        )
    except VmUnavailable as e:
        print(f"vm.py: no VM here: {e}", file=sys.stderr)
        return EXIT_UNAVAILABLE
    if r.timed_out:
        print(f"vm.py: killed after {a.timeout:.0f} s: {r.summary()}", file=sys.stderr)
        return EXIT_TIMEOUT
    if r.rc is None:
        print("vm.py: the guest stopped without an exit code; its console:", file=sys.stderr)
        print(r.console[-3000:], file=sys.stderr)
        return 1
    if r.rc != 0 and not r.output.strip():
        print("vm.py: the command printed nothing; the guest's console:", file=sys.stderr)
        print(r.console[-3000:], file=sys.stderr)
    print(f"vm.py: exit {r.rc} after {r.summary()}", file=sys.stderr)
    return r.rc


if __name__ == "__main__":
    sys.exit(main())
