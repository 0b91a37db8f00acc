"""Registers and stack frame per thread of every kernel in the CUDA binaries (cubin) Warp built,
read from each kernel's ELF ``.nv.info`` attributes (what ptxas decided): occupancy facts without a
GPU, for the kernels ``benchmarks/gpu_aot.py`` compiled here.

    python benchmarks/cubin_registers.py [CACHE_DIR] [--match ffd_tricubic]

Prints one line per forward kernel: its module, name, registers and stack frame bytes (a frame
above zero in a kernel that declares no local arrays means spills). On an sm_90 SM, 65,536
registers are shared by the resident threads: 32 registers allow all 2,048, 128 allow 512.
"""

from __future__ import annotations

import argparse
import struct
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


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("cache_dir", nargs="?", default=".gpu/kcache")
    ap.add_argument("--match", default="", help="only kernels whose name contains this")
    args = ap.parse_args(argv)
    for path in sorted(Path(args.cache_dir).rglob("*.cubin")):
        module = path.parent.name.removeprefix("wp_").rsplit("_", 1)[0]
        for symbol, res in sorted(kernel_resources(path.read_bytes()).items()):
            if "_cuda_kernel_forward" not in symbol or args.match not in symbol:
                continue
            name = symbol.split("_cuda_kernel_forward")[0]
            print(
                f"{module:42} {name:60} {res.get('registers', 0):4d} registers {res.get('frame', 0):6d} B frame"
            )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
