"""Write the default IR calibration table (thesis fig. 3.21) as YAML and CSV next to this file.

Run from the repository root: ``.venv/bin/python plugins/ir_pentax/data/make_tables.py``.
Distances are written in feet, as printed in the thesis; loading converts them with the
exact 1 ft = 0.3048 m, giving back ``default_calibration()`` bit for bit (a test checks).
"""

from __future__ import annotations

from pathlib import Path

from plugins.ir_pentax.calibration import default_calibration, save_calibration

HERE = Path(__file__).resolve().parent


def main() -> None:
    table = default_calibration()
    for name in ("pentax_fig3_21.yaml", "pentax_fig3_21.csv"):
        save_calibration(table, HERE / name, distance_unit="ft")
        print(f"wrote {HERE / name}")


if __name__ == "__main__":
    main()
