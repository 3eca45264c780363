"""Write the README's per-pose figure (docs/images/pose_errors_demo.png) from the demo's calibration.

The demo's validation figure (``pincal demo``'s ``pose_errors_validation.png``: the embedded
SIMULATED TX60 campaign, IGWO + LM on the 110/50 split, seed 0), drawn by the current code,
scaled to 800 pixels wide and stored with a 256-colour palette (about a quarter of the bytes).

Usage: python scripts/make_doc_images.py [--out docs/images/pose_errors_demo.png]
"""

import argparse
import tempfile
from pathlib import Path

from PIL import Image

from pincal.identification import calibrate
from pincal.measurements.datasets import load_default
from pincal.view.plots import plot_pose_errors

DEFAULT_OUT = Path(__file__).resolve().parent.parent / "docs" / "images" / "pose_errors_demo.png"
WIDTH_PX = 800


def main() -> None:
    """Calibrate as the demo does, draw its validation figure, write it scaled and palettised."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", type=Path, default=DEFAULT_OUT, help="PNG to write (default: %(default)s)")
    args = parser.parse_args()
    poe, data = load_default()
    identification, validation = data.split(110, seed=0)  # the demo's split
    result = calibrate(poe, identification, validation=validation, seed=0)
    with tempfile.TemporaryDirectory() as folder:
        drawn = plot_pose_errors(result, Path(folder) / "pose_errors_validation.png")
        with Image.open(drawn) as image:
            height = round(image.height * WIDTH_PX / image.width)
            small = image.convert("RGB").resize((WIDTH_PX, height), Image.Resampling.LANCZOS)
            small.quantize(256).save(args.out, optimize=True)
    print(f"wrote {args.out} ({WIDTH_PX} x {height} px; SIMULATED data: the demo's validation rows)")


if __name__ == "__main__":
    main()
