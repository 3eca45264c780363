"""Write pincal's embedded default data (a simulated TX60 campaign) to pincal/measurements/data/.

Usage: python scripts/make_default_data.py [OUTPUT.csv]
"""

import sys
from pathlib import Path

from pincal.measurements.datasets import DEFAULT_DATA_FILE, write_default_data

if __name__ == "__main__":
    target = (
        Path(sys.argv[1])
        if len(sys.argv) > 1
        else Path(__file__).resolve().parent.parent / "pincal" / "measurements" / "data" / DEFAULT_DATA_FILE
    )
    write_default_data(target)
    print(f"wrote {target} (simulated)")
