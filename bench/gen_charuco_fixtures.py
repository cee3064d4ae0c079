"""Writes ChArUco boards drawn by OpenCV's own CharucoBoard.generateImage into
crates/stereodist/tests/fixtures/charuco/, for tests/it/charuco.rs to check stereodist's
board layout (which squares hold markers, the marker ids, their bits and turn, the
corner ids) against OpenCV's, and to find the boards in them.

    python3 bench/gen_charuco_fixtures.py

Needs opencv-python >= 4.7 (cv2.aruco.CharucoBoard). Each board is drawn at SQUARE_PX
pixels a square with a white margin of MARGIN_PX, not the legacy pattern (OpenCV's
default); the file name says the board: charuco_COLSxROWS_DICT.png.
"""

import os

import cv2

SQUARE_PX = 60
MARGIN_PX = 30
BOARDS = [
    ((7, 5), "DICT_4X4_50"),
    ((6, 6), "DICT_5X5_100"),
    ((5, 8), "DICT_6X6_250"),
    ((4, 3), "DICT_7X7_1000"),
]

HERE = os.path.dirname(os.path.abspath(__file__))
OUT = os.path.join(HERE, "..", "crates", "stereodist", "tests", "fixtures", "charuco")


def main():
    os.makedirs(OUT, exist_ok=True)
    for (cols, rows), name in BOARDS:
        d = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, name))
        board = cv2.aruco.CharucoBoard((cols, rows), 0.030, 0.0225, d)
        assert not board.getLegacyPattern()
        size = (cols * SQUARE_PX + 2 * MARGIN_PX, rows * SQUARE_PX + 2 * MARGIN_PX)
        img = board.generateImage(size, marginSize=MARGIN_PX, borderBits=1)
        short = name[len("DICT_"):].lower()
        path = os.path.join(OUT, f"charuco_{cols}x{rows}_{short}.png")
        cv2.imwrite(path, img)
        print(path, img.shape)


if __name__ == "__main__":
    main()
