"""Writes OpenCV's predefined ArUco dictionaries (4x4 to 7x7, 50 to 1000 markers) as Rust
data, so stereodist reads ChArUco boards without OpenCV at build or run time.

    python3 bench/gen_aruco_dicts.py > crates/stereodist/src/calib/charuco/dictionaries.rs

Needs opencv-python (cv2.aruco). The dictionaries of one marker size are prefixes of its
1000-marker one (checked below), so each size is one table; a dictionary is a size, a
marker count and OpenCV's maxCorrectionBits. A marker's code holds its bits row-major,
the first (top-left) bit the most significant, 1 = white, as
cv2.aruco.Dictionary.getBitsFromByteList gives them.
"""

import cv2
import numpy as np

SIZES = [4, 5, 6, 7]
COUNTS = [50, 100, 250, 1000]


def code(bits):
    n = bits.shape[0]
    c = 0
    for r in range(n):
        for col in range(n):
            c = (c << 1) | int(bits[r, col])
    return c


def main():
    out = []
    out.append("//! OpenCV's predefined ArUco dictionaries, written by `bench/gen_aruco_dicts.py`")
    out.append(f"//! from opencv-python {cv2.__version__} (do not edit): one table of 1000 codes per")
    out.append("//! marker size, bits row-major with the top-left bit most significant, 1 = white.")
    out.append("")
    dicts = []
    for ms in SIZES:
        big = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, f"DICT_{ms}X{ms}_1000"))
        for n in COUNTS:
            d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, f"DICT_{ms}X{ms}_{n}"))
            assert (d.bytesList == big.bytesList[:n]).all(), (ms, n)
            assert d.markerSize == ms
            dicts.append((ms, n, d.maxCorrectionBits))
        codes = [
            code(cv2.aruco.Dictionary.getBitsFromByteList(big.bytesList[i : i + 1], ms))
            for i in range(big.bytesList.shape[0])
        ]
        out.append(f"/// The {ms}x{ms} markers, in id order.")
        # Six codes a line; rustfmt would put the long ones one a line (1000 lines each).
        out.append("#[rustfmt::skip]")
        out.append(f"pub(super) const CODES_{ms}X{ms}: [u64; {len(codes)}] = [")
        width = (ms * ms + 3) // 4
        for i in range(0, len(codes), 6):
            out.append("    " + " ".join(f"0x{c:0{width}x}," for c in codes[i : i + 6]))
        out.append("];")
        out.append("")
    out.append("/// `(marker size, markers, maxCorrectionBits)` of every dictionary, as OpenCV's")
    out.append("/// `DICT_{size}X{size}_{markers}`.")
    out.append(f"pub(super) const DICTIONARIES: [(usize, usize, u32); {len(dicts)}] = [")
    for ms, n, c in dicts:
        out.append(f"    ({ms}, {n}, {c}),")
    out.append("];")
    print("\n".join(out))


if __name__ == "__main__":
    main()
