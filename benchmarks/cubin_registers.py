"""Registers and stack frame per thread of every kernel in the CUDA binaries (cubin) Warp built,
read from each kernel's ELF ``.nv.info`` attributes (what ptxas decided): occupancy facts without a
GPU, for the kernels ``benchmarks/gpu_aot.py`` compiled here.

    python benchmarks/cubin_registers.py [CACHE_DIR] [--match ffd_tricubic] [--sass]

Prints one line per forward kernel: its module, name, registers and stack frame bytes (a frame
above zero in a kernel that declares no local arrays means spills). On an sm_90 SM, 65,536
registers are shared by the resident threads: 32 registers allow all 2,048, 128 allow 512.

``--sass`` adds each kernel's static instruction mix (its SASS, every instruction once, branches
not weighted), through ``cuobjdump --dump-sass``: for an issue-bound kernel the count per element
is what to cut (FFD's one-point kernel, measured issue-bound by Nsight Compute, spends 136 of its
instructions on constant loads, ``ULDC``/``LDC``). cuobjdump and the nvdisasm it calls come as
small PyPI wheels (``pip install nvidia-cuda-cuobjdump nvidia-cuda-nvdisasm``); the script finds
them on the PATH or in those packages.
"""

from __future__ import annotations

import argparse
import collections
import os
import re
import shutil
import struct
import subprocess
from pathlib import Path

EIATTR_FRAME_SIZE = 0x11
EIATTR_REGCOUNT = 0x2F
EIFMT_SVAL = 4  # attribute with a size and a value


def kernel_resources(cubin: bytes) -> dict[str, dict[str, int]]:
    """``{kernel symbol: {"registers": r, "frame": bytes}}`` of one cubin (64-bit ELF)."""
    shoff = struct.unpack_from("<Q", cubin, 0x28)[0]
    shentsize, shnum, shstrndx = struct.unpack_from("<HHH", cubin, 0x3A)
    # (name, type, flags, addr, offset, size, link, info, align, entsize) per section
    sections = [struct.unpack_from("<IIQQQQIIQQ", cubin, shoff + i * shentsize) for i in range(shnum)]

    def cstr(base: int, offset: int) -> str:
        end = cubin.index(b"\0", base + offset)
        return cubin[base + offset : end].decode()

    names_at = sections[shstrndx][4]
    symtab = next(s for s in sections if s[1] == 2)  # SHT_SYMTAB
    strtab_at = sections[symtab[6]][4]
    symbols = [
        cstr(strtab_at, struct.unpack_from("<I", cubin, symtab[4] + i * 24)[0])
        for i in range(symtab[5] // 24)
    ]
    out: dict[str, dict[str, int]] = {}
    for sec in sections:
        if cstr(names_at, sec[0]) != ".nv.info":
            continue
        pos, end = sec[4], sec[4] + sec[5]
        while pos < end:
            fmt, attr, size = struct.unpack_from("<BBH", cubin, pos)
            if fmt != EIFMT_SVAL:
                pos += 4
                continue
            if attr in (EIATTR_REGCOUNT, EIATTR_FRAME_SIZE):
                index, value = struct.unpack_from("<II", cubin, pos + 4)
                key = "registers" if attr == EIATTR_REGCOUNT else "frame"
                out.setdefault(symbols[index], {})[key] = value
            pos += 4 + size
    return out


def _tool(name: str) -> str | None:
    """``name`` on the PATH, else in the ``nvidia-cuda-<name>`` wheel's ``bin``."""
    found = shutil.which(name)
    if found:
        return found
    try:
        import nvidia
    except ImportError:
        return None
    for root in getattr(nvidia, "__path__", []):
        for cand in Path(root).glob(f"*/bin/{name}"):
            if not os.access(cand, os.X_OK):
                cand.chmod(0o755)  # wheels may drop the executable bit
            return str(cand)
    return None


def instruction_mix(cubin: Path) -> dict[str, collections.Counter]:
    """``{kernel symbol: Counter(opcode -> count)}`` of the SASS in ``cubin`` (needs cuobjdump and
    nvdisasm)."""
    cuobjdump, nvdisasm = _tool("cuobjdump"), _tool("nvdisasm")
    if cuobjdump is None or nvdisasm is None:
        raise SystemExit(
            "--sass needs cuobjdump and nvdisasm: pip install nvidia-cuda-cuobjdump nvidia-cuda-nvdisasm"
        )
    env = dict(os.environ, PATH=f"{Path(nvdisasm).parent}{os.pathsep}{os.environ.get('PATH', '')}")
    text = subprocess.run(
        [cuobjdump, "--dump-sass", str(cubin)], capture_output=True, text=True, env=env
    ).stdout
    out = {}
    for symbol, body in re.findall(r"Function : (\S+)\n(.*?)(?=\n\s+Function : |\Z)", text, re.S):
        out[symbol] = collections.Counter(
            re.findall(r"/\*[0-9a-f]{4}\*/\s+(?:@!?U?P[0-9T] )?([A-Z0-9_]+)", body)
        )
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache_dir", nargs="?", default=".gpu/kcache")
    ap.add_argument("--match", default="", help="only kernels whose name contains this")
    ap.add_argument("--sass", action="store_true", help="also each kernel's static instruction mix")
    args = ap.parse_args(argv)
    for path in sorted(Path(args.cache_dir).rglob("*.cubin")):
        module = path.parent.name.removeprefix("wp_").rsplit("_", 1)[0]
        mix = instruction_mix(path) if args.sass else {}
        for symbol, res in sorted(kernel_resources(path.read_bytes()).items()):
            if "_cuda_kernel_forward" not in symbol or args.match not in symbol:
                continue
            name = symbol.split("_cuda_kernel_forward")[0]
            print(
                f"{module:42} {name:60} {res.get('registers', 0):4d} registers {res.get('frame', 0):6d} B frame"
            )
            if symbol in mix:
                ops = mix[symbol]
                top = ", ".join(f"{op} {k}" for op, k in ops.most_common(10))
                print(f"{'':42} {sum(ops.values()):6d} instructions: {top}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
