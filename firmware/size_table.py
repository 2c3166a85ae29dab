"""Code size of the kernel and of the firmware image, and RAM per tracked mode.

Code: ``arm-none-eabi-size`` (Berkeley format, where .text includes read-only data) of each
kernel object, at the image's optimisation level and at -Os, and of the linked image with and
without the test vectors. RAM per mode: ``arm-none-eabi-nm -S`` of ram_probe.o objects, whose
symbols are one ``mgw_tracker`` and one ``mgw_mode`` built with the MGW_MAX_TAPS / MGW_MAX_HIST
encoded in the object's name (``taps1024_hist128.o``) or with the defaults (``default.o``).

CAN side: the same for the frame objects (mgw_frames, mgw_e2e, the generated mgw_dbc, mgw_channel),
which the test image does not link, and the code a firmware keeps of kernel + link + frames:
a partial link (``ld -r --gc-sections``) of all these objects rooted at every global function
of the hand-written ones, so that the generated functions nothing calls are dropped, as in an
image linked with --gc-sections.

Usage: size_table.py [--size TOOL] [--nm TOOL] [--ld TOOL] --image fw.elf
                     [--vectors-object vectors_data.o] [--probe OBJ ...] [--label=-O2]
                     --kernel OBJ... [--kernel-os OBJ...] [--frames OBJ...] [--frames-os OBJ...]
                     [--generated mgw_dbc.o]
"""

from __future__ import annotations

import argparse
import os
import re
import subprocess
import sys
import tempfile

DEFAULT_TAPS, DEFAULT_HIST = 4096, 256


def berkeley_sizes(tool: str, paths: list[str]) -> dict[str, tuple[int, int, int]]:
    """file name -> (text, data, bss)."""
    lines = subprocess.run([tool, "-B", *paths], check=True, capture_output=True, text=True).stdout
    rows = {}
    for line in lines.splitlines()[1:]:
        words = line.split()
        rows[os.path.basename(words[5])] = (int(words[0]), int(words[1]), int(words[2]))
    return rows


def symbol_sizes(tool: str, path: str) -> dict[str, int]:
    out = subprocess.run([tool, "-S", path], check=True, capture_output=True, text=True).stdout
    sizes = {}
    for line in out.splitlines():
        words = line.split()
        if len(words) == 4:
            sizes[words[3]] = int(words[1], 16)
    return sizes


def gc_linked_text(ld: str, nm: str, size: str, objects: list[str], generated: list[str],
                   only: list[str] | None = None) -> int:
    """.text of ``objects`` after ``ld -r --gc-sections`` rooted at the global functions of the
    objects not named in ``generated`` (what an image calling all of their API keeps), or,
    with ``only``, of the objects named there."""
    roots = set()
    for path in objects:
        name = os.path.basename(path)
        if name in generated or (only is not None and name not in only):
            continue
        out = subprocess.run([nm, "-g", "--defined-only", path], check=True, capture_output=True,
                             text=True).stdout
        roots.update(w[2] for w in (line.split() for line in out.splitlines())
                     if len(w) == 3 and w[1] == "T")
    with tempfile.TemporaryDirectory() as tmp:
        linked = os.path.join(tmp, "linked.o")
        subprocess.run([ld, "-r", "--gc-sections", *(f"--undefined={r}" for r in sorted(roots)),
                        *objects, "-o", linked], check=True)
        return berkeley_sizes(size, [linked])["linked.o"][0]


def probe_limits(path: str) -> tuple[int, int]:
    name = os.path.basename(path)
    taps = re.search(r"taps(\d+)", name)
    hist = re.search(r"hist(\d+)", name)
    return (int(taps.group(1)) if taps else DEFAULT_TAPS, int(hist.group(1)) if hist else DEFAULT_HIST)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--size", default="arm-none-eabi-size")
    parser.add_argument("--nm", default="arm-none-eabi-nm")
    parser.add_argument("--ld", default="arm-none-eabi-ld")
    parser.add_argument("--image", required=True)
    parser.add_argument("--vectors-object", help="object of the test vectors linked into the image")
    parser.add_argument("--probe", action="append", default=[])
    parser.add_argument("--label", default="-O2", help="optimisation of the --kernel objects")
    parser.add_argument("--kernel", nargs="+", required=True, help="kernel objects of the image")
    parser.add_argument("--kernel-os", nargs="*", default=[], help="the same objects built -Os")
    parser.add_argument("--frames", nargs="*", default=[],
                        help="CAN-side objects (frames, E2E, generated layout, channel)")
    parser.add_argument("--frames-os", nargs="*", default=[], help="the same objects built -Os")
    parser.add_argument("--generated", nargs="*", default=["mgw_dbc.o"],
                        help="objects whose functions are kept only when called")
    parser.add_argument("--node-api", nargs="*", default=[],
                        help="objects whose functions, with the kernel's, are what a gateway node "
                             "image calls (mgw_gateway.o mgw_channel.o)")
    args = parser.parse_args(argv)

    main_sizes = berkeley_sizes(args.size, args.kernel)
    os_sizes = berkeley_sizes(args.size, args.kernel_os) if args.kernel_os else {}
    print("Code size, Cortex-M4F float build (bytes; .text includes read-only data)")
    head = f"  {'':<24} {'.text ' + args.label:>10} {'.data':>6} {'.bss':>6}"
    print(head + (f" {'.text -Os':>10}" if os_sizes else ""))
    totals = [0, 0, 0, 0]
    for name, (text, data, bss) in main_sizes.items():
        small = os_sizes.get(name, (0, 0, 0))[0]
        totals = [totals[0] + text, totals[1] + data, totals[2] + bss, totals[3] + small]
        print(f"  {name:<24} {text:>10} {data:>6} {bss:>6}" + (f" {small:>10}" if os_sizes else ""))
    print(f"  {f'kernel ({len(main_sizes)} objects)':<24} {totals[0]:>10} {totals[1]:>6} {totals[2]:>6}"
          + (f" {totals[3]:>10}" if os_sizes else ""))
    if args.frames:
        frames = berkeley_sizes(args.size, args.frames)
        frames_os = berkeley_sizes(args.size, args.frames_os) if args.frames_os else {}
        for name, (text, data, bss) in frames.items():
            small = frames_os.get(name, (0, 0, 0))[0]
            note = "  (generated; before --gc-sections)" if name in args.generated else ""
            print(f"  {name:<24} {text:>10} {data:>6} {bss:>6}"
                  + (f" {small:>10}" if frames_os else "") + note)
        linked = gc_linked_text(args.ld, args.nm, args.size, args.kernel + args.frames,
                                args.generated)
        line = f"  {'kernel+channel+frames, gc':<26}{linked:>9} {'':>6} {'':>6}"
        if frames_os and args.kernel_os:
            line += f" {gc_linked_text(args.ld, args.nm, args.size, args.kernel_os + args.frames_os, args.generated):>10}"
        print(line)
        if args.node_api:
            only = [os.path.basename(p) for p in args.kernel] + args.node_api
            line = f"  {'gateway node image, gc':<26}"
            line += f"{gc_linked_text(args.ld, args.nm, args.size, args.kernel + args.frames, args.generated, only):>9}"
            line += f" {'':>6} {'':>6}"
            if frames_os and args.kernel_os:
                line += f" {gc_linked_text(args.ld, args.nm, args.size, args.kernel_os + args.frames_os, args.generated, only):>10}"
            print(line)
        print("  gc: linked with --gc-sections, rooted at every function of the hand-written")
        print("  objects; of the generated mgw_dbc.o only what mgw_frames.o calls remains")
        if args.node_api:
            print("  gateway node image: rooted at the kernel's and " + ", ".join(args.node_api) + "'s")
            print("  functions only (a gateway fed by the FPGA filter: no DAQ or accelerator frames)")

    image = berkeley_sizes(args.size, [args.image])[os.path.basename(args.image)]
    print(f"  {'test image':<24} {image[0]:>10} {image[1]:>6} {image[2]:>6}")
    if args.vectors_object:
        vec = berkeley_sizes(args.size, [args.vectors_object])[os.path.basename(args.vectors_object)]
        print(f"  {'  without test vectors':<24} {image[0] - vec[0]:>10} {image[1]:>6} {image[2]:>6}")
    print("  image .bss: the driver's one static mgw_tracker; .data: newlib's errno block, libm's")
    print("  version flag, the fault message; the 16 KiB stack (linker script) is not counted")

    if args.probe:
        print("RAM per tracked mode, float build (bytes)")
        print(f"  {'MGW_MAX_TAPS':>12} {'MGW_MAX_HIST':>12} {'mgw_tracker':>12} {'mgw_mode':>9}")
        for path in args.probe:
            taps, hist = probe_limits(path)
            sizes = symbol_sizes(args.nm, path)
            print(f"  {taps:>12} {hist:>12} {sizes['ram_probe_tracker']:>12} {sizes['ram_probe_mode']:>9}")
        print("  mgw_tracker: filtering in software (mgw_tracker_process); mgw_mode: estimator only,")
        print("  the filter runs elsewhere (FPGA) and mgw_mode_update gets its decimated output")
    return 0


if __name__ == "__main__":
    sys.exit(main())
